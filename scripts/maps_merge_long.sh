#!/usr/bin/env bash
# Issue 16, ten merged traversals of a long route without keeping the drives: each traversal
# is simulated, merged into the map (`run --map --update-map`), and deleted (a 9 km traversal
# is 3.9 GB of scans). After every step it prints the map's keyframes and size and how a
# held-out query drive localises against it (error against gt/world_poses.csv).
#
# Usage (from the repository root, after `cargo build --release -p radar-slam-cli`):
#   nice bash scripts/maps_merge_long.sh <out dir> <first map> <query dataset> <route csv> <world seed>
# e.g. (the README's 9 km figures, about 80 minutes on 2 cores):
#   B=target/release/radar-slam; R=../shared/data/oxford/full_seq_1/gt/radar_odometry.csv
#   $B simulate -o s9k_a --route $R --world-seed 900 --seed 31 && $B map build s9k_a -o s9k.db
#   $B simulate -o s9k_b --route $R --world-seed 900 --seed 32 --traffic 8 --duration 120 --start-offset 4000
#   nice bash scripts/maps_merge_long.sh /tmp/m9k s9k.db s9k_b $R 900
# Environment: RADAR_SLAM (default target/release/radar-slam), REVERSED_AT (default 6).
set -euo pipefail
out=$1; first=$2; query=$3; route=$4; w=$5
bin=${RADAR_SLAM:-target/release/radar-slam}
reversed_at=${REVERSED_AT:-6}
mkdir -p "$out"
map=$out/merged.map
cp "$first" "$map"
printf '[output]\nmcap = false\n' > "$out/run.toml"
report() { # step
  local step=$1
  $bin map info "$map" --json > "$out/info$step.json"
  $bin map localise "$query" --map "$map" -o "$out/loc$step" --json > "$out/loc$step.json"
  python3 - "$out/info$step.json" "$out/loc$step.json" "$step" "$out/run$step.txt" <<'PY'
import json, os, sys
info = json.load(open(sys.argv[1])); loc = json.load(open(sys.argv[2])); m = loc["metrics_vs_world_gt"] or {}
extra = ""
if os.path.exists(sys.argv[4]):
    extra = " | " + " ; ".join(l.strip() for l in open(sys.argv[4]) if "merged" in l or "re-optimised" in l)
print(f"step {sys.argv[3]:>2}: sessions {len(info['sessions'])}, keyframes {info['keyframes']}, "
      f"{info['file_bytes'] / 1e6:.1f} MB, query localised {100 * loc['localised_share']:.1f} %, "
      f"median {m.get('position_error_median_m', float('nan')):.3f} m, "
      f"p95 {m.get('position_error_p95_m', float('nan')):.3f} m, false fixes {m.get('false_fixes')}" + extra,
      flush=True)
PY
}
report 1
for i in 2 3 4 5 6 7 8 9 10; do
  traffic=$(( 3 + (i * 7) % 6 ))
  rev=(); [ "$i" = "$reversed_at" ] && rev=(--reverse)
  $bin simulate -o "$out/t" --route "$route" --world-seed "$w" --seed $((500 + i)) \
    --traffic "$traffic" "${rev[@]}" > /dev/null
  $bin run "$out/t" -o "$out/run$i" -q --map "$map" --update-map -c "$out/run.toml" > "$out/run$i.txt"
  rm -rf "$out/t"
  report "$i"
done
