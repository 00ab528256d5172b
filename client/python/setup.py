"""Build step of the safetymap package: the gRPC stubs of safetymap/v1/safetymap.proto are
generated into the package (safetymap/v1/) by protoc and grpc_python_plugin, the Debian packages
protobuf-compiler and protobuf-compiler-grpc, the same compiler as the C++ build and the same
release as python3-protobuf's runtime. The .proto is read from ../../proto (this source tree)
or from $SAFETYMAP_PROTO_DIR; $PROTOC and $GRPC_PYTHON_PLUGIN name the tools when they are not
on PATH. Everything else is in pyproject.toml."""
import os
import shutil
import subprocess

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = os.path.dirname(os.path.abspath(__file__))
PROTO = "safetymap/v1/safetymap.proto"


def proto_dir():
    directory = os.environ.get("SAFETYMAP_PROTO_DIR") or os.path.join(HERE, "..", "..", "proto")
    if not os.path.isfile(os.path.join(directory, PROTO)):
        raise SystemExit(f"safetymap: {PROTO} is not in {os.path.abspath(directory)}; set "
                         "SAFETYMAP_PROTO_DIR to the proto/ folder of the Safety Map sources")
    return directory


def tool(variable, name, debian_package):
    path = os.environ.get(variable) or shutil.which(name)
    if not path:
        raise SystemExit(f"safetymap: {name} not found (Debian package {debian_package}); "
                         f"install it or set {variable}")
    return path


class BuildPyWithStubs(build_py):
    def run(self):
        super().run()
        protoc = tool("PROTOC", "protoc", "protobuf-compiler")
        plugin = tool("GRPC_PYTHON_PLUGIN", "grpc_python_plugin", "protobuf-compiler-grpc")
        out = self.build_lib
        subprocess.run([protoc, "-I", proto_dir(), f"--python_out={out}", f"--grpc_out={out}",
                        f"--plugin=protoc-gen-grpc={plugin}", PROTO], check=True)
        open(os.path.join(out, "safetymap", "v1", "__init__.py"), "w").close()


setup(cmdclass={"build_py": BuildPyWithStubs})
