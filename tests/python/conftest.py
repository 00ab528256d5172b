"""Fixtures of the Python client's tests: the build's binaries and a real safetymapd
(tests/support/safetymapd.py). run_python_client_test.sh sets SAFETYMAP_SOURCE_DIR and
SAFETYMAP_BUILD_DIR and runs pytest in a venv where the package is pip-installed."""
import os
import subprocess
import sys

import pytest

SOURCE_DIR = os.environ["SAFETYMAP_SOURCE_DIR"]
BUILD_DIR = os.environ["SAFETYMAP_BUILD_DIR"]
sys.path.insert(0, os.path.join(SOURCE_DIR, "tests", "support"))
from safetymapd import Safetymapd  # noqa: E402

SAFETYMAPD = os.path.join(BUILD_DIR, "server", "safetymapd")
CLI = os.path.join(BUILD_DIR, "cli", "safetymap")


def run_cli(*args, check=True):
    """The CLI's stdout (it must exit 0 when check)."""
    result = subprocess.run([CLI, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    if check and result.returncode != 0:
        raise AssertionError(f"safetymap {' '.join(args)}: {result.stderr}")
    return result


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with Safetymapd(SAFETYMAPD, str(tmp_path_factory.mktemp("safetymapd"))) as s:
        yield s


@pytest.fixture
def client(server):
    import safetymap
    with safetymap.Client(server.address, timeout=60) as c:
        yield c
