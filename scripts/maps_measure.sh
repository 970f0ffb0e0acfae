#!/usr/bin/env bash
# Issue 16 measurements on held-out simulated worlds: cross-session place recognition
# recall@N (plot per world) and localisation of other-day traversals (same direction
# part-way, further along, reversed) against a one-session map.
#
# Usage (from the repository root, after `cargo build -p radar-slam-cli` and
# `cargo build -p radar-map --example recall`):
#   nice bash scripts/maps_measure.sh <out dir> <world seed>...
# e.g. nice bash scripts/maps_measure.sh /tmp/maps-measure 301 302 303
# Each world takes about 3-4 minutes on 2 cores. Prints one line per run; the recall curves
# are <out>/w<seed>/recall.{csv,svg}, the localisation summaries <out>/w<seed>/loc_*/localisation.json.
set -euo pipefail
out=$1; shift
bin=${RADAR_SLAM:-target/debug/radar-slam}
recall=${RECALL:-target/debug/examples/recall}
mkdir -p "$out"
for w in "$@"; do
  d=$out/w$w; mkdir -p "$d"
  $bin simulate -o "$d/map" --world-seed "$w" --seed 11 --duration 60 --traffic 4 >/dev/null 2>&1
  $bin map build "$d/map" -o "$d/map.db" >/dev/null
  total=$(python3 -c "import json;print(json.load(open('$d/map/sim.json'))['route']['samples'][-1]['s'])")
  mapped=$(python3 -c "import json;print(json.load(open('$d/map/sim.json'))['summary']['distance_m'])")
  $bin simulate -o "$d/same" --world-seed "$w" --seed 12 --duration 40 --traffic 8 --start-offset 20 >/dev/null 2>&1
  $bin simulate -o "$d/partway" --world-seed "$w" --seed 13 --duration 25 --traffic 4 --start-offset 200 >/dev/null 2>&1
  rev_offset=$(python3 -c "print(max(0.0, $total - $mapped + 30))")
  $bin simulate -o "$d/reversed" --world-seed "$w" --seed 14 --duration 40 --traffic 4 --reverse --start-offset "$rev_offset" >/dev/null 2>&1
  echo "world $w: $( $recall "$d/map.db" "$d/map" "$d/same" "$d/recall" )"
  for q in same partway reversed; do
    $bin map localise "$d/$q" --map "$d/map.db" -o "$d/loc_$q" --json > "$d/loc_$q.json"
    python3 - "$d/loc_$q.json" "$w" "$q" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); m = s["metrics_vs_world_gt"] or {}
print(f"world {sys.argv[2]} {sys.argv[3]:9s}: scans {s['scans']}, first fix {s['first_fix_frame']}, "
      f"localised {100*s['localised_share']:.1f} %, median {m.get('position_error_median_m')}, "
      f"p95 {m.get('position_error_p95_m')}, max {m.get('position_error_max_m')}, false fixes {m.get('false_fixes')}, "
      f"closures {s['stats']['closures']}, {s['elapsed_s']:.1f} s")
PY
  done
done
