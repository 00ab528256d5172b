#!/usr/bin/env bash
# Durations of three PUMA 560 paths (docs/trajectory.md, "Durations on three paths"): the
# time-optimal timing against the fastest uniform scaling and against the segment retiming of
# the same waypoints, each from `safetymap local check-trajectory --json`.
#   scripts/trajectory-durations.sh [BUILD_DIR]   (default: build)
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${1:-build}/cli/safetymap
DIR=$(mktemp -d)
trap 'rm -rf "$DIR"' EXIT

# A path of 201 waypoints over 2 s from q_a to q_b (a cosine blend), written as t,q1..q6.
write_path() {
  python3 - "$@" <<'EOF'
import math, sys
out, qa, qb = sys.argv[1], [float(v) for v in sys.argv[2].split(",")], [float(v) for v in sys.argv[3].split(",")]
with open(out, "w") as f:
    f.write("t," + ",".join("q%d" % (j + 1) for j in range(len(qa))) + "\n")
    for k in range(201):
        t = 2.0 * k / 200
        w = 0.5 - 0.5 * math.cos(math.pi * t / 2.0)
        f.write(",".join(repr(v) for v in [t] + [a + (b - a) * w for a, b in zip(qa, qb)]) + "\n")
EOF
}

PAPER_PAYLOAD="--payload-mass 2 --payload-com 0.05,0.01,0.015 --payload-inertia 0.02,0.03,0.04,0,0,0"
write_path "$DIR/smooth.csv" 0,0.3,-0.5,0,0.4,0 1.5,0.8,-1.2,0.9,-0.1,0.8
write_path "$DIR/wrist.csv" 0,0.3,-0.5,-1.5,0.4,-2.5 0,0.3,-0.5,2.5,0.4,2.5
write_path "$DIR/bar.csv" -0.8,0.3,-0.5,0,0.4,0 0.8,0.3,-0.5,0,0.4,0

run() {  # name, csv, acceleration limits a1,...,a6, flags
  local name=$1 csv=$2 accel=$3
  shift 3
  "$BIN" local check-trajectory --urdf robots/puma560.urdf --trajectory "$csv" \
    --resolution 10 "$@" --json >"$DIR/linear.json" 2>/dev/null
  "$BIN" local check-trajectory --urdf robots/puma560.urdf --trajectory "$csv" \
    --time-optimal --grid 1000 --period 0.01 --acceleration-limits "$accel" "$@" --json >"$DIR/timed.json" 2>/dev/null
  python3 - "$name" "$csv" "$DIR/linear.json" "$DIR/timed.json" <<'EOF'
import json, sys
name, csv = sys.argv[1], sys.argv[2]
linear, timed = json.load(open(sys.argv[3])), json.load(open(sys.argv[4]))
times = [float(line.split(",")[0]) for line in open(csv).read().split("\n")[1:] if line]
span = times[-1] - times[0]
# Uniform time scaling multiplies every ratio by the same factor: the fastest one that holds
# every limit between the samples stretches the input by the larger verified ratio.
uniform = span * max(linear.get("verified_max_ratio", 0), linear.get("verified_joint_velocity_ratio", 0))
retimed = span + linear["retimed"].get("added_time_s", 0) if "retimed" in linear else float("nan")
t = timed["time_optimal"]
share = {}
for l in t.get("limiting", []):
    kind = l.get("limit", "TIME_OPTIMAL_LIMIT_POINT_SPEED")  # proto3 JSON omits the first value
    if kind == "TIME_OPTIMAL_LIMIT_POINT_SPEED":
        what = "%s on %s" % (l.get("point", ""), l.get("region", ""))
    else:
        what = "%s %s" % (l["joint"], kind.replace("TIME_OPTIMAL_LIMIT_JOINT_", "").lower())
    share[what] = share.get(what, 0) + l.get("s_end", 0) - l.get("s_begin", 0)
top = sorted(share.items(), key=lambda kv: -kv[1])[:2]
print("| %s | %.3f s | %.3f s | %.3f s | %.3f s%s | %s |" % (
    name, span, uniform, retimed, t["duration_s"], "" if t.get("converged") else " (NOT converged)",
    ", ".join("%s (%.0f %%)" % (k, 100 * v / span) for k, v in top)))
EOF
}

echo "| path | input | uniform scaling | retimed | time-optimal | time-optimal limited by (share of s) |"
echo "|---|---|---|---|---|---|"
run "smooth: every joint, the paper's payload as a box, a tool point" "$DIR/smooth.csv" \
  3,4,4,4,4,4 --region chest --poi tool=0,0,0.15 $PAPER_PAYLOAD \
  --payload-box 0,0,0.05,0.05,0.04,0.06
run "wrist: joints 4 and 6 only, a tool point" "$DIR/wrist.csv" 3,4,4,20,20,20 --region chest \
  --poi tool=0,0,0.1
run "bar: joint 1 only, the paper's payload as a 0.6 m bar" "$DIR/bar.csv" 3,4,4,4,4,4 \
  --region chest $PAPER_PAYLOAD --payload-box 0,0,0.3,0.02,0.02,0.3
