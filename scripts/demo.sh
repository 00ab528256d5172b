#!/usr/bin/env bash
# Worked example of the local CLI on the shipped PUMA 560 with the paper's payload.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=./build/cli/safetymap
Q=0.3,0.8,-1.2,0.4,0.9,0.2
echo "== safetymap local inspect --robot puma560 --q $Q --u 1,0,0 --json"
$BIN local inspect --robot puma560 --q "$Q" --u 1,0,0 --json 2>/dev/null
echo
for U in 1,0,0 -1,0,0 0,1,0 0,-1,0 0,0,1 0,0,-1; do
  echo "== safetymap local query --robot puma560 --q $Q --u $U  (paper payload, POI 0.1 m along the tool)"
  $BIN local query --robot puma560 --q "$Q" --u "$U" --payload-mass 2 \
    --payload-com 0.05,0.01,0.015 --payload-inertia 0.2,0.3,0.4,0,0,0 --poi 0,0,0.1 \
    --method rotation_locked --json 2>/dev/null
  echo
done
