#!/usr/bin/env bash
# Short calls next to heavy ones (docs/reliability.md, "Memory and fairness"): QueryPoint's
# latency alone, then while four UpdatePayload calls from four other callers (connections) run
# over the 100 000-sample PUMA 560 map at once, measured in this one run. Builds nothing: give
# the build directory (default ./build).
# Usage: scripts/bench-fairness.sh [BUILD_DIR] [SECONDS]   (default: build, 10 s per measurement)
set -euo pipefail
BUILD=${1:-build}
SECONDS_EACH=${2:-10}
SERVER=$BUILD/server/safetymapd
CLI=$BUILD/client/safetymap
LOAD=$BUILD/client/safetymap-load
for binary in "$SERVER" "$CLI" "$LOAD"; do
  [[ -x $binary ]] || { echo "bench-fairness: $binary not found; build it first" >&2; exit 2; }
done

WORK=$(mktemp -d)
SERVER_PID=
HEAVY_PID=
cleanup() {
  if [[ -n $HEAVY_PID ]]; then kill "$HEAVY_PID" 2>/dev/null || true; fi
  if [[ -n $SERVER_PID ]]; then kill -TERM "$SERVER_PID" 2>/dev/null || true; wait "$SERVER_PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT

"$SERVER" --db "$WORK/bench.db" --listen 127.0.0.1:0 --port-file "$WORK/port" 2>"$WORK/safetymapd.log" &
SERVER_PID=$!
for _ in $(seq 300); do
  [[ -s $WORK/port ]] && grep -q '^.* serving ' "$WORK/safetymapd.log" && break
  sleep 0.1
done
ADDRESS=127.0.0.1:$(cat "$WORK/port")
echo "== build the 100000-sample PUMA 560 map" >&2
MAP=$("$CLI" build-map --server "$ADDRESS" --robot puma560 --samples 100000 --no-progress --json |
  grep -o '"map_id":"[0-9]*"' | head -1 | grep -o '[0-9]*')

PAYLOAD=(--payload-mass 2 --payload-com 0.05,0.01,0.015 --payload-inertia 0.2,0.3,0.4,0,0,0)
QUERY=(--server "$ADDRESS" --json --no-progress --duration "$SECONDS_EACH" --warmup 2 --workload query
  --robot puma560 "${PAYLOAD[@]}" --poi 0,0,0.1 --axis 0,0,1 --connections 2 --in-flight 8)
POIS=()
for k in 1 2 3 4 5 6 7 8; do POIS+=(--poi "0,0,0.0$k"); done

echo "== QueryPoint alone, 2 connections x 8 in flight" >&2
"$LOAD" "${QUERY[@]}" >"$WORK/alone.json"
echo "== the same while 4 callers each run UpdatePayload (map $MAP, 8 points) without pause" >&2
"$LOAD" --server "$ADDRESS" --json --no-progress --duration $((SECONDS_EACH + 6)) --warmup 1 --workload payload \
  --map "$MAP" "${PAYLOAD[@]}" "${POIS[@]}" --connections 4 --in-flight 1 --deadline 60 >"$WORK/heavy.json" &
HEAVY_PID=$!
sleep 3
"$LOAD" "${QUERY[@]}" >"$WORK/beside.json"
wait "$HEAVY_PID"
HEAVY_PID=

python3 - "$WORK" <<'PY'
import json, os, sys
work = sys.argv[1]
r = {k: json.load(open(os.path.join(work, k + ".json"))) for k in ("alone", "beside", "heavy")}
def line(name, x):
    l = x["latency_ms"]
    print(f"{name:<28} {x['calls_per_s']:>9.1f} calls/s  p50 {l['p50']:.3f} ms  p99 {l['p99']:.3f} ms  "
          f"max {l['max']:.3f} ms  errors {x['errors']}")
line("QueryPoint alone", r["alone"])
line("QueryPoint beside 4 heavy", r["beside"])
line("UpdatePayload x 4 callers", r["heavy"])
a, b = r["alone"]["latency_ms"]["p99"], r["beside"]["latency_ms"]["p99"]
print(f"QueryPoint p99 beside the heavy calls / alone: {b / a:.2f}")
print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
PY
