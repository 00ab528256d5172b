#!/usr/bin/env bash
# Installs every Debian 12 package the Safety Map service needs to build, run and test.
# Idempotent and non-interactive. Run as root (or through sudo).
set -euo pipefail

PACKAGES=(
  # toolchain
  build-essential cmake ninja-build pkg-config git ca-certificates
  # core physics
  libeigen3-dev liburdfdom-dev liburdfdom-headers-dev libnlopt-cxx-dev libnlopt-dev
  # URDF collision meshes read by the CLI (STL, COLLADA, OBJ) and their convex hulls
  libassimp-dev libqhull-dev
  # service
  libgrpc++-dev libgrpc-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libsqlite3-dev sqlite3 libspdlog-dev libfmt-dev
  # the PostgreSQL store (libpq), and the server its tests start (initdb, pg_ctl; run as the
  # package's `postgres` user when the tests run as root, through util-linux `runuser`)
  libpq-dev postgresql-15
  # JSON documents (nlohmann/json) and SHA-256 (OpenSSL's libcrypto)
  nlohmann-json3-dev libssl-dev
  # tests and benchmarks (KDL is an independent reference, never linked into the product)
  googletest libgtest-dev libgmock-dev libbenchmark-dev
  liborocos-kdl-dev libkdl-parser-dev
  # integration tests and the Python example client
  python3 python3-grpcio python3-protobuf openssl libxml2-utils
  # the Python client package (client/python): installed with pip into a venv over the system
  # packages, without a package index (stubs by protobuf-compiler-grpc's grpc_python_plugin),
  # and its pytest suite
  python3-venv python3-pip python3-setuptools python3-wheel python3-numpy python3-pytest
  # the resource tests' client that never reads its replies (raw HTTP/2)
  python3-h2
  # deploy/ static check (tests/deploy parses the YAML)
  python3-yaml
  # sanitizer and fuzz builds in .ci/run: clang 14, its sanitizer and libFuzzer runtimes,
  # llvm-symbolizer (llvm) for readable reports
  clang libclang-rt-14-dev llvm
  # the format check (ctest format_check: scripts/check-format.sh)
  clang-format
  # `script`, the pseudo-terminal of the progress-bar tests (essential in Debian; named here)
  bsdutils
  # the HTTP endpoint (dashboard and JSON API): cpp-httplib with its OpenSSL, zlib and Brotli
  libcpp-httplib-dev libssl-dev zlib1g-dev libbrotli-dev
  # the dashboard's chart library and browser tests: Node.js (npm below), and Debian's Chromium
  # for playwright-core
  nodejs chromium
)

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

# npm: Debian's package, unless the installed Node.js brings its own (as NodeSource's does).
if ! command -v npm > /dev/null; then missing+=(npm); fi

if [ "${#missing[@]}" -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages already installed"
else
  echo "install-deps: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -q
  $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# npm packages, exactly as package-lock.json pins them, into the build tree's node_modules/:
# plotly.js-cartesian-dist-min (served by safetymapd at /vendor/plotly.min.js) and playwright-core (the
# browser tests drive /usr/bin/chromium; no browser is downloaded). SAFETYMAP_BUILD_DIR: the
# build directory (default build/).
# Skipped only where the script runs without the source tree (deploy/Dockerfile's first step).
ROOT=$(cd "$(dirname "$0")/.." && pwd)
BUILD_DIR=${SAFETYMAP_BUILD_DIR:-$ROOT/build}
if [ -f "$ROOT/package-lock.json" ]; then
  mkdir -p "$BUILD_DIR"
  cp "$ROOT/package.json" "$ROOT/package-lock.json" "$BUILD_DIR/"
  (cd "$BUILD_DIR" && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --ignore-scripts --no-audit --no-fund)
  echo "install-deps: npm packages in $BUILD_DIR/node_modules"
else
  echo "install-deps: no package-lock.json beside scripts/; npm packages not installed"
fi
