#!/usr/bin/env bash
# Issue 16, merging ten traversals: simulates ten drives of one held-out world (other seeds,
# traffic 3-8 vehicles, one of them reversed), builds a map from the first (`run --save-map`)
# and merges the others one by one (`run --map --update-map`: thinning, inter-session edges,
# re-optimisation of the multi-session graph). After every step it prints the map's
# keyframes and file size and how a further held-out traversal localises against the merged
# map (`map localise`, error against gt/world_poses.csv), next to the one-session map.
#
# Usage (from the repository root, after `cargo build -p radar-slam-cli`):
#   nice bash scripts/maps_merge_measure.sh <out dir> <world seed> [drive seconds]
# e.g. nice bash scripts/maps_merge_measure.sh /tmp/maps-merge 401 30   (about 3 minutes, dev)
# Environment: RADAR_SLAM (default target/debug/radar-slam), PYTHON (default python3),
# REVERSED_AT (which traversal is reversed, default 6), RUN_CONFIG (a run configuration for
# the merging runs, e.g. one with `[merge] reoptimise = false`), SURVEYED=1 (the first map from the
# first drive's ground truth, `map build --poses gt`: a surveyed map, held by later merges).
# Simulated drives already in <out dir> are reused. Results of worlds 401-403: README "Maps".
set -euo pipefail
out=$1; w=$2; secs=${3:-30}
bin=${RADAR_SLAM:-target/debug/radar-slam}
py=${PYTHON:-python3}
reversed_at=${REVERSED_AT:-6}
mkdir -p "$out"
sim() { # dir seed traffic offset [--reverse]
  local d=$1 seed=$2 traffic=$3 offset=$4; shift 4
  [ -d "$d" ] || $bin simulate -o "$d" --world-seed "$w" --seed "$seed" --duration "$secs" \
    --traffic "$traffic" --start-offset "$offset" "$@" >/dev/null 2>&1
}
sim "$out/t1" 501 4 0
# the reversed drive covers the same stretch the other way: start where the forward one ends
total=$($py -c "import json;print(json.load(open('$out/t1/sim.json'))['route']['samples'][-1]['s'])")
mapped=$($py -c "import json;print(json.load(open('$out/t1/sim.json'))['summary']['distance_m'])")
rev_offset=$($py -c "print(max(0.0, $total - $mapped))")
for i in 2 3 4 5 6 7 8 9 10; do
  traffic=$(( 3 + (i * 7) % 6 )); offset=$(( (i * 3) % 10 ))
  if [ "$i" = "$reversed_at" ]; then
    sim "$out/t$i" $((500 + i)) "$traffic" "$rev_offset" --reverse
  else
    sim "$out/t$i" $((500 + i)) "$traffic" "$offset"
  fi
done
# the held-out query: another day, more traffic, started a little way in
sim "$out/query" 599 6 12
map=$out/merged.map
rm -f "$map"
if [ "${SURVEYED:-0}" = 1 ]; then
  $bin map build "$out/t1" -o "$map" --poses gt >/dev/null
else
  $bin run "$out/t1" -o "$out/run1" -q --save-map "$map" >/dev/null
fi
cp "$map" "$out/one_session.map"
report() { # step
  local step=$1
  $bin map info "$map" --json > "$out/info$step.json"
  $bin map localise "$out/query" --map "$map" -o "$out/loc$step" --json > "$out/loc$step.json"
  $py - "$out/info$step.json" "$out/loc$step.json" "$step" "$out/run$step/stdout.txt" <<'PY'
import json, os, sys
info = json.load(open(sys.argv[1])); loc = json.load(open(sys.argv[2])); m = loc["metrics_vs_world_gt"] or {}
reopt = ""
if os.path.exists(sys.argv[4]):
    reopt = next((l.strip() for l in open(sys.argv[4]) if "re-optimised" in l), "")
    merged = next((l.strip() for l in open(sys.argv[4]) if "merged into" in l), "")
    reopt = (merged.split(": ", 2)[-1] + "; " + reopt.split(": ", 1)[-1]) if merged else reopt
print(f"step {sys.argv[3]:>2}: sessions {len(info['sessions'])}, keyframes {info['keyframes']}, "
      f"{info['file_bytes'] / 1e6:.2f} MB, query localised {100 * loc['localised_share']:.1f} %, "
      f"median {m.get('position_error_median_m', float('nan')):.3f} m, "
      f"p95 {m.get('position_error_p95_m', float('nan')):.3f} m, false fixes {m.get('false_fixes')}"
      + (f" | {reopt}" if reopt else ""), flush=True)
PY
}
report 1
for i in 2 3 4 5 6 7 8 9 10; do
  mkdir -p "$out/run$i"
  $bin run "$out/t$i" -o "$out/run$i" -q --map "$map" --update-map ${RUN_CONFIG:+-c "$RUN_CONFIG"} \
    > "$out/run$i/stdout.txt"
  report "$i"
done
