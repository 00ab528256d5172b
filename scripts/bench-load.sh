#!/usr/bin/env bash
# Load benchmark of safetymapd on loopback (issue 6 figures). Builds nothing: give the build
# directory of a release build (default ./build). Starts safetymapd on a temporary database,
# builds the 100 000-sample PUMA 560 map, then measures in this one run:
#   - grpc.health.v1 Check (the empty baseline) and QueryPoint (PUMA 560 with the paper's
#     payload, one point of interest, every velocity mode) at 16 calls in flight;
#   - UpdatePayload over the 100 000-sample map, reflected mass only, one call at a time: at
#     the tip (the checked figure), then with the point of interest as well;
#   - QueryPoint again while four callers (connections) each run UpdatePayload with 8 points
#     without pause: short calls beside heavy ones (docs/reliability.md, "Memory and fairness").
# Usage: scripts/bench-load.sh [BUILD_DIR] [SECONDS]   (default: build, 10 s per measurement)
set -euo pipefail
BUILD=${1:-build}
SECONDS_EACH=${2:-10}
SERVER=$BUILD/server/safetymapd
CLI=$BUILD/cli/safetymap
LOAD=$BUILD/load/safetymap-load
for binary in "$SERVER" "$CLI" "$LOAD"; do
  [[ -x $binary ]] || { echo "bench-load: $binary not found; build it first" >&2; exit 2; }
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

"$SERVER" --db "$WORK/bench.db" --listen 127.0.0.1:0 --port-file "$WORK/port" \
  --metrics-listen 127.0.0.1:0 2>"$WORK/safetymapd.log" &
SERVER_PID=$!
for _ in $(seq 300); do
  [[ -s $WORK/port ]] && grep -q '^.* serving ' "$WORK/safetymapd.log" && break
  sleep 0.1
done
ADDRESS=127.0.0.1:$(cat "$WORK/port")
METRICS=$(grep -o 'metrics_listening address=[0-9.:]*' "$WORK/safetymapd.log" | cut -d= -f2)

# The paper's payload (docs/paper_experiment.md, scripts/demo.sh) and a tool point 0.1 m out.
PAYLOAD=(--payload-mass 2 --payload-com 0.05,0.01,0.015 --payload-inertia 0.2,0.3,0.4,0,0,0)
POI=(--poi 0,0,0.1)
echo "== build the 100000-sample PUMA 560 map" >&2
MAP=$("$CLI" build-map --server "$ADDRESS" --robot puma560 --samples 100000 --no-progress --json |
  grep -o '"map_id":"[0-9]*"' | head -1 | grep -o '[0-9]*')

COMMON=(--server "$ADDRESS" --metrics "$METRICS" --json --no-progress --duration "$SECONDS_EACH")
echo "== health Check, 2 connections x 8 in flight" >&2
"$LOAD" "${COMMON[@]}" --warmup 2 --workload health --connections 2 --in-flight 8 >"$WORK/health.json"
echo "== QueryPoint, 2 connections x 8 in flight" >&2
"$LOAD" "${COMMON[@]}" --warmup 2 --workload query --robot puma560 "${PAYLOAD[@]}" "${POI[@]}" --axis 0,0,1 \
  --connections 2 --in-flight 8 >"$WORK/query.json"
echo "== UpdatePayload over map $MAP, reflected mass only, 1 in flight: the tip, then also the point" >&2
"$LOAD" "${COMMON[@]}" --warmup 1 --workload payload --map "$MAP" "${PAYLOAD[@]}" >"$WORK/payload.json"
"$LOAD" "${COMMON[@]}" --warmup 1 --workload payload --map "$MAP" "${PAYLOAD[@]}" "${POI[@]}" >"$WORK/payload_poi.json"

echo "== QueryPoint again while 4 callers each run UpdatePayload (map $MAP, 8 points) without pause" >&2
POIS=()
for k in 1 2 3 4 5 6 7 8; do POIS+=(--poi "0,0,0.0$k"); done
"$LOAD" --server "$ADDRESS" --json --no-progress --duration $((SECONDS_EACH + 6)) --warmup 1 --workload payload \
  --map "$MAP" "${PAYLOAD[@]}" "${POIS[@]}" --connections 4 --in-flight 1 --deadline 60 >"$WORK/heavy.json" &
HEAVY_PID=$!
sleep 3
"$LOAD" "${COMMON[@]}" --warmup 2 --workload query --robot puma560 "${PAYLOAD[@]}" "${POI[@]}" --axis 0,0,1 \
  --connections 2 --in-flight 8 >"$WORK/beside.json"
wait "$HEAVY_PID"
HEAVY_PID=

python3 - "$WORK" <<'EOF'
import json, os, sys
work = sys.argv[1]
r = {k: json.load(open(os.path.join(work, k + ".json")))
     for k in ("health", "query", "payload", "payload_poi", "beside", "heavy")}
def line(name, x):
    l = x["latency_ms"]
    cpu = x["server_cpu_s_per_call"]
    print(f"{name:<14} {x['calls_per_s']:>9.0f} calls/s  p50 {l['p50']:.3f} ms  p99 {l['p99']:.3f} ms  "
          f"p99.9 {l['p999']:.3f} ms  max {l['max']:.3f} ms  errors {x['errors']}  "
          f"cpu/call client {1e6 * x['client_cpu_s_per_call']:.1f} us server "
          + (f"{1e6 * cpu:.1f} us" if cpu is not None else "?"))
for name in ("health", "query", "payload", "payload_poi", "beside", "heavy"):
    line(name, r[name])
q, h, p = r["query"], r["health"], r["payload"]
ratio = q["calls_per_s"] / h["calls_per_s"]
def verdict(ok): return "yes" if ok else "NO"
print()
print(f"QueryPoint >= 15000 calls/s at 16 in flight: {q['calls_per_s']:.0f}  {verdict(q['calls_per_s'] >= 15000)}")
print(f"QueryPoint p99 < 2 ms:                       {q['latency_ms']['p99']:.3f} ms  {verdict(q['latency_ms']['p99'] < 2)}")
print(f"QueryPoint >= 70 % of the Check baseline:    {100 * ratio:.1f} %  {verdict(ratio >= 0.7)}")
print(f"UpdatePayload p50 < 100 ms (100k, tip):     {p['latency_ms']['p50']:.1f} ms  {verdict(p['latency_ms']['p50'] < 100)}")
print(f"  (with the point of interest too: p50 {r['payload_poi']['latency_ms']['p50']:.1f} ms)")
print(f"QueryPoint p99 beside 4 heavy callers / alone: {r['beside']['latency_ms']['p99'] / q['latency_ms']['p99']:.2f}"
      f"  ({r['beside']['errors']} errors)")
print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
EOF
