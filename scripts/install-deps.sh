#!/usr/bin/env bash
# Installs every Debian 12 package the Safety Map service needs to build, run and test.
# Idempotent and non-interactive. Run as root (or through sudo).
set -euo pipefail

PACKAGES=(
  # toolchain
  build-essential cmake ninja-build pkg-config git ca-certificates
  # core physics
  libeigen3-dev liburdfdom-dev liburdfdom-headers-dev libnlopt-cxx-dev libnlopt-dev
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
)

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ "${#missing[@]}" -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
