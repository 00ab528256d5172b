#!/usr/bin/env python3
"""The installed C++ package used as a consumer would (docs/clients.md): `cmake --install` of the
build into a prefix under the build tree, the out-of-tree examples/cpp project configured with
find_package(SafetyMap) against it and built, a tiny program compiled with nothing but
pkg-config, the control-loop example run, and the client programs (the pkg-config one, the
trajectory example) run against a real safetymapd.

  run_install_test.py --source-dir S --build-dir B --cmake CMAKE --cxx CXX [--launcher L]
"""
import argparse
import os
import re
import shutil
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from safetymapd import Safetymapd  # noqa: E402


def run(command, env=None, cwd=None):
    """Runs a command; its output on failure, and returns its stdout."""
    print("+ " + " ".join(command), flush=True)
    result = subprocess.run(command, env=env, cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    if result.returncode != 0:
        print(result.stdout)
        sys.exit(f"install test: exit status {result.returncode} of {command[0]}")
    return result.stdout


def expect(condition, what, output):
    if not condition:
        print(output)
        sys.exit("install test: " + what)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--source-dir", required=True)
    parser.add_argument("--build-dir", required=True)
    parser.add_argument("--cmake", required=True)
    parser.add_argument("--cxx", required=True)
    parser.add_argument("--launcher", default="")
    args = parser.parse_args()
    source = os.path.abspath(args.source_dir)
    build = os.path.abspath(args.build_dir)
    # Inside the build tree, at a fixed place: ccache (base_dir) then hits across runs.
    work = os.path.join(build, "install-test")
    prefix = os.path.join(work, "prefix")
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)

    run([args.cmake, "--install", build, "--prefix", prefix])
    for path in ["include/safetymap/core/dynamics/dynamics.hpp",
                 "include/safetymap/core/common/version.hpp",
                 "include/safetymap/safetymap/v1/safetymap.pb.h",
                 "include/safetymap/safetymap/v1/safetymap.grpc.pb.h",
                 "include/safetymap/client/library/client.hpp",
                 "lib/libsafetymap-core.a", "lib/libsafetymap-client.a",
                 "lib/cmake/SafetyMap/SafetyMapConfig.cmake",
                 "lib/cmake/SafetyMap/SafetyMapConfigVersion.cmake",
                 "lib/pkgconfig/safetymap-core.pc", "lib/pkgconfig/safetymap-client.pc",
                 "share/safetymap/proto/safetymap/v1/safetymap.proto"]:
        expect(os.path.exists(os.path.join(prefix, path)), "not installed: " + path, "")

    # 1. find_package: the examples project, out of tree.
    examples = os.path.join(work, "examples")
    configure = [args.cmake, "-S", os.path.join(source, "examples", "cpp"), "-B", examples,
                 "-G", "Ninja", "-DCMAKE_PREFIX_PATH=" + prefix, "-DCMAKE_CXX_COMPILER=" + args.cxx,
                 "-DCMAKE_BUILD_TYPE=RelWithDebInfo"]
    if args.launcher:
        configure.append("-DCMAKE_CXX_COMPILER_LAUNCHER=" + args.launcher)
    run(configure)
    run([args.cmake, "--build", examples, "-j2"])

    # The version file: 0.x accepts the same minor version only.
    probe = os.path.join(work, "version-probe")
    os.makedirs(probe)
    with open(os.path.join(probe, "CMakeLists.txt"), "w") as f:
        f.write("cmake_minimum_required(VERSION 3.25)\nproject(probe LANGUAGES CXX)\n"
                "find_package(SafetyMap 0.2 CONFIG QUIET)\n"
                "message(STATUS \"0.2 found: ${SafetyMap_FOUND}\")\n"
                "find_package(SafetyMap 0.1 CONFIG REQUIRED)\n"
                "message(STATUS \"0.1 found: ${SafetyMap_FOUND} ${SafetyMap_VERSION}\")\n")
    out = run([args.cmake, "-S", probe, "-B", os.path.join(probe, "build"),
               "-DCMAKE_PREFIX_PATH=" + prefix, "-DCMAKE_CXX_COMPILER=" + args.cxx])
    expect("0.2 found: 0" in out, "find_package(SafetyMap 0.2) accepted the 0.1 package", out)
    expect("0.1 found: 1 0.1." in out, "find_package(SafetyMap 0.1) failed", out)

    # 2. pkg-config alone: the flags it gives compile and link a program of both libraries.
    env = dict(os.environ, PKG_CONFIG_PATH=os.path.join(prefix, "lib", "pkgconfig"))
    version = run(["pkg-config", "--modversion", "safetymap-core", "safetymap-client"], env=env)
    flags = run(["pkg-config", "--cflags", "--libs", "safetymap-client", "safetymap-core"],
                env=env).split()
    tiny = os.path.join(work, "pkg_config_client")
    compiler = ([args.launcher] if args.launcher else []) + [args.cxx]
    run(compiler + ["-std=c++20", "-O1", os.path.join(source, "tests", "install",
                                                      "pkg_config_client.cpp"),
                    "-o", tiny] + flags)

    # 3. The control loop: no server, no allocation in the loop.
    loop = run([os.path.join(examples, "control_loop"),
                os.path.join(source, "robots", "ur5e.urdf"), "--states", "300"])
    print(loop)
    expect("robot ur5e: 6 joints" in loop, "control_loop: no robot line", loop)
    expect("heap allocations in the loop: 0" in loop, "control_loop allocated", loop)
    scaling = re.search(r"velocity scaling factor: ([0-9.]+)", loop)
    expect(scaling and 0.0 < float(scaling.group(1)) <= 1.0, "control_loop: no scaling", loop)

    # 4. Against a real safetymapd.
    with Safetymapd(os.path.join(build, "server", "safetymapd"), os.path.join(work, "server")) \
            as server:
        out = run([tiny, server.address])
        print(out)
        for line in ["version " + version.split()[0], "health SERVING", "robots 3",
                     "body regions 12", "error NOT_FOUND: "]:
            expect(line in out, "pkg_config_client: no '" + line + "'", out)
        expect("no_such_robot" in out, "the NOT_FOUND message does not name the robot", out)

        # The trajectory example prints the server's scaling factor, all 17 digits: the same
        # as the Python package of this build tree gets for the same waypoints.
        csv = os.path.join(source, "examples", "trajectories", "ur5e_sweep.csv")
        out = run([os.path.join(examples, "check_trajectory"), csv, "--robot", "ur5e",
                   "--server", server.address, "--region", "hand_fingers", "--resolution", "4"])
        print(out)
        printed = re.search(r"velocity scaling factor \(ISO/TS 15066\): (\S+)", out)
        expect(printed, "check_trajectory: no scaling factor", out)
        sys.path.insert(0, os.path.join(build, "proto", "python"))
        import safetymap
        t, q = safetymap.read_trajectory_csv(csv)
        with safetymap.Client(server.address, timeout=60) as client:
            want = client.check_trajectory("ur5e", t, q, regions=["hand_fingers"], resolution=4,
                                           detail="summary")
        expect(float(printed.group(1)) == want.iso_scaling < 1,
               f"check_trajectory printed {printed.group(1)}, the server says "
               f"{want.iso_scaling!r}", out)
        expect(f"{want.checked_samples} samples checked" in out, "no sample count", out)
        expect("binding at t = 0.48 s (segment 5, step 5): tip on hand_fingers" in out,
               "no binding location", out)

    print("install test: passed")


if __name__ == "__main__":
    main()
