#!/usr/bin/env bash
# Runs the dashboard's browser test (dashboard.test.mjs) against a real safetymapd: starts the
# daemon with tokens on free ports, runs the test in headless Debian Chromium through
# playwright-core, and stops the daemon whatever the outcome. Usage: run-dashboard-test.sh BUILD_DIR
set -euo pipefail
BUILD_DIR=$(cd "$1" && pwd)
HERE=$(cd "$(dirname "$0")" && pwd)
NODE_MODULES=${SAFETYMAP_NODE_MODULES_DIR:-$BUILD_DIR/node_modules}
for need in "$NODE_MODULES/playwright-core" "$NODE_MODULES/plotly.js-cartesian-dist-min"; do
  if [ ! -d "$need" ]; then
    echo "dashboard test: $need is missing; run scripts/install-deps.sh (npm ci into the build dir)" >&2
    exit 1
  fi
done
command -v node > /dev/null || { echo "dashboard test: node is missing (scripts/install-deps.sh)" >&2; exit 1; }
[ -x /usr/bin/chromium ] || { echo "dashboard test: /usr/bin/chromium is missing (scripts/install-deps.sh)" >&2; exit 1; }

WORK=$(mktemp -d)
ARTIFACTS="$BUILD_DIR/web-test-artifacts"
mkdir -p "$ARTIFACTS"
ADMIN_TOKEN="admin-$(od -An -N16 -tx1 /dev/urandom | tr -d ' \n')"
READER_TOKEN="reader-$(od -An -N16 -tx1 /dev/urandom | tr -d ' \n')"
printf 'admin %s\nreader %s\n' "$ADMIN_TOKEN" "$READER_TOKEN" > "$WORK/tokens"
chmod 600 "$WORK/tokens"

"$BUILD_DIR/server/safetymapd" --db "$WORK/dashboard.db" --listen 127.0.0.1:0 \
  --port-file "$WORK/port" --http-listen 127.0.0.1:0 --tokens-file "$WORK/tokens" \
  2> "$ARTIFACTS/safetymapd.log" &
DAEMON=$!
stop_daemon() {
  kill -TERM "$DAEMON" 2> /dev/null || true
  for _ in $(seq 1 200); do kill -0 "$DAEMON" 2> /dev/null || break; sleep 0.1; done
  kill -KILL "$DAEMON" 2> /dev/null || true
  rm -rf "$WORK"
}
trap stop_daemon EXIT

HTTP=""
for _ in $(seq 1 300); do
  HTTP=$(grep -o 'http_listening address=127\.0\.0\.1:[0-9]*' "$ARTIFACTS/safetymapd.log" | cut -d= -f2 || true)
  if [ -n "$HTTP" ] && grep -q ' serving ' "$ARTIFACTS/safetymapd.log"; then break; fi
  kill -0 "$DAEMON" 2> /dev/null || { cat "$ARTIFACTS/safetymapd.log" >&2; exit 1; }
  sleep 0.1
done
[ -n "$HTTP" ] || { echo "dashboard test: safetymapd did not listen for HTTP" >&2; exit 1; }

DASHBOARD_URL="http://$HTTP" GRPC_ADDRESS="127.0.0.1:$(cat "$WORK/port")" \
  ADMIN_TOKEN="$ADMIN_TOKEN" READER_TOKEN="$READER_TOKEN" NODE_MODULES="$NODE_MODULES" \
  CLI="$BUILD_DIR/cli/safetymap" ARTIFACTS="$ARTIFACTS" \
  node "$HERE/dashboard.test.mjs"
