#!/usr/bin/env bash
# Soak test of issue 15: a long simulated drive run with `--publish` while a subscriber
# (`radar-slam listen`) is killed and restarted several times. Checks that every output is
# written and that the poses are identical to a run without publishing, and reports both runs'
# resident memory over time: the SLAM map grows with the keyframes kept for loop closure in
# both, and publishing (with its subscriber coming and going) must add nothing on top.
#
#   bash scripts/soak.sh [seconds of driving (default 500, about 2000 scans; `all` for the
#                         whole route)] [work dir]
#
# ROUTE=<gt csv> follows a recorded route instead of the procedural loop, e.g. the 9 km
# traversal: ROUTE=../shared/data/oxford/full_seq_1/gt/radar_odometry.csv bash scripts/soak.sh all
# Uses target/debug/radar-slam (build it first: cargo build -p radar-slam-cli), or BIN=...
set -euo pipefail
SECONDS_DRIVEN=${1:-500}
WORK=${2:-/tmp/rel/soak}
BIN=${BIN:-target/debug/radar-slam}
ROUTE=${ROUTE:-loop}
SERVICE="soak/$$"
mkdir -p "$WORK"
DATA="$WORK/data"
DURATION=()
[ "$SECONDS_DRIVEN" = all ] || DURATION=(--duration "$SECONDS_DRIVEN")
if [ ! -d "$DATA/radar" ]; then
    start=$(date +%s)
    "$BIN" simulate -o "$DATA" --route "$ROUTE" "${DURATION[@]}" --seed 21 --traffic 4
    echo "simulated in $(( $(date +%s) - start )) s"
fi
echo "dataset: $(ls "$DATA/radar" | wc -l) scans"

# Resident memory of process $1, one "epoch_s kB" line per second into $2 while it runs.
sample_rss() {
    : > "$2"
    while kill -0 "$1" 2>/dev/null; do
        rss=$(ps -o rss= -p "$1" 2>/dev/null || true)
        [ -n "$rss" ] && echo "$(date +%s) $rss" >> "$2"
        sleep 1
    done
}
# "first, after 10 s, last, max" of an RSS file, MB
rss_report() {
    awk -v what="$2" 'NR == 1 { first = $2 } { last = $2; if ($2 > max) max = $2 } NR == 10 { early = $2 }
         END { printf "RSS MB (%s): first %.0f, after 10 s %.0f, last %.0f, max %.0f (%d samples)\n", what, first / 1024, early / 1024, last / 1024, max / 1024, NR }' "$1"
}

# reference run, no publishing: its memory is the baseline the published run is held to
"$BIN" run "$DATA" -o "$WORK/plain" -q > "$WORK/plain.log" &
PLAIN=$!
sample_rss "$PLAIN" "$WORK/rss_plain.txt"
wait "$PLAIN"
tail -n 3 "$WORK/plain.log"

# published run, with a subscriber killed and restarted
"$BIN" run "$DATA" -o "$WORK/published" -q --publish "$SERVICE" > "$WORK/published.log" &
RUN=$!
: > "$WORK/rss.txt"
restarts=0
while kill -0 "$RUN" 2>/dev/null; do
    "$BIN" listen "$SERVICE" --timeout 30 > "$WORK/listen_$restarts.txt" 2>/dev/null &
    LISTEN=$!
    for _ in 1 2 3 4 5 6 7 8 9 10; do
        rss=$(ps -o rss= -p "$RUN" 2>/dev/null || true)
        [ -n "$rss" ] && echo "$(date +%s) $rss" >> "$WORK/rss.txt"
        sleep 1
    done
    kill "$LISTEN" 2>/dev/null || true
    wait "$LISTEN" 2>/dev/null || true
    restarts=$((restarts + 1))
done
wait "$RUN"
echo "subscriber restarts: $restarts"
for f in odometry.csv poses.csv poses_kitti.txt poses_tum.txt loop_closures.csv run.mcap trajectory.png summary.json; do
    [ -f "$WORK/published/$f" ] || { echo "missing $f"; exit 1; }
done
if cmp -s "$WORK/plain/poses.csv" "$WORK/published/poses.csv" && cmp -s "$WORK/plain/odometry.csv" "$WORK/published/odometry.csv"; then
    echo "poses identical with and without publishing"
else
    echo "POSES DIFFER"; exit 1
fi
rss_report "$WORK/rss_plain.txt" "plain run"
rss_report "$WORK/rss.txt" "published run"
# memory the publisher adds: the two runs' peaks side by side
paste <(sort -k2 -n "$WORK/rss_plain.txt" | tail -1) <(sort -k2 -n "$WORK/rss.txt" | tail -1) |
    awk '{ printf "peak RSS published - plain: %+.1f MB\n", ($4 - $2) / 1024 }'
tail -n 3 "$WORK/published.log"
