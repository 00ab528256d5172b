#!/usr/bin/env bash
# Times GetMap views of two 1 000 000-sample PUMA 560 maps (25 cm and 5 cm cuboids) over the JSON
# API: the first view by a fresh safetymapd (read from the store) and the same view again
# (cached), with the bytes of each answer and the load of the machine, RUNS times (a fresh daemon
# per map and run; the maps are built once). Logs, asserts nothing (docs/api.md, "Views of a
# map", quotes its figures).
#   scripts/measure-map-views.sh BUILD_DIR [SAMPLES] [RUNS]
set -euo pipefail
build=${1:?usage: measure-map-views.sh BUILD_DIR [SAMPLES] [RUNS]}
samples=${2:-1000000}
runs=${3:-3}
work=$(mktemp -d)
db=$work/views.db
daemon_pid=
cleanup() {
  if [[ -n $daemon_pid ]]; then kill "$daemon_pid" 2>/dev/null || true; wait "$daemon_pid" || true; fi
  rm -rf "$work"
}
trap cleanup EXIT

log() { echo "$(date -u +%H:%M:%S) load $(cut -d' ' -f1-3 /proc/loadavg): $*"; }

for side in 0.25 0.05; do
  log "building a $samples-sample map at $side m"
  "$build/cli/safetymap" local build-map --db "$db" --robot puma560 --samples "$samples" \
    --cuboid-side "$side" --no-progress --json >"$work/build-$side.json"
  log "built: $(head -c 300 "$work/build-$side.json")"
done
# The bytes a first view reads: the cuboids column and one value column, per map.
python3 - "$db" <<'PY'
import sqlite3, sys
db = sqlite3.connect(sys.argv[1])
for map_id, name, size in db.execute(
        "SELECT map_id, name, length(data) FROM map_figure_columns "
        "WHERE name IN ('cuboids', 'reflected_mass.median.0') ORDER BY map_id, name"):
    print(f"map {map_id} column {name}: {size} bytes")
for map_id, size in db.execute(
        "SELECT map_id, sum(length(data)) FROM map_figure_columns GROUP BY map_id"):
    print(f"map {map_id} every column: {size} bytes")
PY

start_daemon() {
  rm -f "$work/port"
  "$build/server/safetymapd" --db "$db" --listen 127.0.0.1:0 --port-file "$work/port" \
    --http-listen 127.0.0.1:0 >"$work/daemon.log" 2>&1 &
  daemon_pid=$!
  for _ in $(seq 600); do
    http_port=$(grep -o 'http_listening address=127.0.0.1:[0-9]*' "$work/daemon.log" |
      head -1 | sed 's/.*://') || true
    [[ -n ${http_port:-} && -s $work/port ]] && return 0
    sleep 0.1
  done
  echo "safetymapd did not start:" >&2
  cat "$work/daemon.log" >&2
  exit 1
}
stop_daemon() {
  kill "$daemon_pid"
  wait "$daemon_pid" || true
  daemon_pid=
}

# One view: seconds, bytes of the JSON answer (uncompressed) and the HTTP status.
view() {
  local what=$1 body=$2
  curl -s -o "$work/answer.json" -w '%{time_total} s, %{size_download} bytes, HTTP %{http_code}' \
    -H 'Content-Type: application/json' -d "$body" "http://127.0.0.1:$http_port/v1/GetMap" \
    >"$work/timing"
  log "$what: $(cat "$work/timing")"
}

for run in $(seq "$runs"); do
for id in 1 2; do
  log "run $run"
  side=$([[ $id == 1 ]] && echo 0.25 || echo 0.05)
  mass='{"map":{"mapId":"'$id'"},"directions":[0],"view":{"figure":"VIEW_FIGURE_REFLECTED_MASS"}}'
  safe_min='{"map":{"mapId":"'$id'"},"regions":["hand_fingers"],"view":{"figure":"VIEW_FIGURE_SAFE_VELOCITY","statistic":"VIEW_STATISTIC_MIN"}}'
  safe_median='{"map":{"mapId":"'$id'"},"regions":["hand_fingers"],"view":{"figure":"VIEW_FIGURE_SAFE_VELOCITY"}}'
  faster='{"map":{"mapId":"'$id'"},"regions":["hand_fingers"],"view":{"figure":"VIEW_FIGURE_FRACTION_FASTER"}}'
  start_daemon
  view "map $id ($side m) mass median, direction 0, first (fresh daemon, from the store)" "$mass"
  view "map $id ($side m) mass median, direction 0, cached" "$mass"
  view "map $id ($side m) mass p95, direction 0, first of its column (cached cuboids)" "${mass/\"figure\"/\"statistic\":\"VIEW_STATISTIC_P95\",\"figure\"}"
  view "map $id ($side m) safe velocity min, all directions (their mass max columns read)" "$safe_min"
  if [[ $run == 1 ]]; then  # the sample views, once: they decode 1 000 000 samples
    view "map $id ($side m) safe velocity median, all directions, first (decodes the samples)" "$safe_median"
    view "map $id ($side m) safe velocity median, all directions, cached" "$safe_median"
    view "map $id ($side m) fraction faster, all directions, cached" "$faster"
  fi
  stop_daemon
done
done
