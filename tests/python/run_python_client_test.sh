#!/usr/bin/env bash
# The Python client package as a user installs it (docs/clients.md): a venv over Debian's
# python3-grpcio, python3-protobuf and python3-numpy, `pip install --no-index
# --no-build-isolation ./client/python` into it, then its pytest suite (tests/python) against a
# real safetymapd and the CLI of this build.
# Usage: run_python_client_test.sh PYTHON SOURCE_DIR BUILD_DIR
set -euo pipefail
PYTHON=$1 SOURCE_DIR=$(cd "$2" && pwd) BUILD_DIR=$(cd "$3" && pwd)
WORK=$BUILD_DIR/python-client-test
rm -rf "$WORK"
mkdir -p "$WORK"
"$PYTHON" -m venv --system-site-packages "$WORK/venv"
"$WORK/venv/bin/python" -m pip install --no-index --no-build-isolation --disable-pip-version-check \
  --quiet "$SOURCE_DIR/client/python"
cd "$WORK"  # not the source tree: the installed package is the one imported
SAFETYMAP_SOURCE_DIR=$SOURCE_DIR SAFETYMAP_BUILD_DIR=$BUILD_DIR \
  "$WORK/venv/bin/python" -m pytest -p no:cacheprovider -q -rs "$SOURCE_DIR/tests/python"
