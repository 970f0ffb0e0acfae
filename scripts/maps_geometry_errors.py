"""A map's geometry against the simulator's world truth (issue 16): how far its keyframes are
from `gt/world_poses.csv` (map frame = its first keyframe's world pose), and how biased each
session's edges are (scale and yaw per metre of edge, against the truth of the keyframes they
join). Each session's `source` in the map must be the simulated dataset it came from.

    python3 scripts/maps_geometry_errors.py <map.db> [<edge count after each merge step>,...]

With the edge counts (`sum(edges)` of `radar-slam map info --json` after each step of
`scripts/maps_merge_measure.sh`) the edges are grouped by the merge that added them
(approximately when later merges removed closures as inconsistent: the counts shift);
without, all edges are one group.
"""
import csv
import math
import os
import sqlite3
import sys


def compose(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


def inverse(a):
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2])


def wrap(t):
    return (t + math.pi) % (2 * math.pi) - math.pi


def pct(v, q):
    v = sorted(v)
    return v[round((len(v) - 1) * q)] if v else float("nan")


def main():
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    db = sqlite3.connect(sys.argv[1])
    world = {}
    for sid, src in db.execute("SELECT id, source FROM sessions"):
        with open(os.path.join(src, "gt", "world_poses.csv")) as f:
            world[sid] = {int(r["radar_timestamp"]): (float(r["x"]), float(r["y"]), float(r["yaw"]))
                          for r in csv.DictReader(f)}
    rows = db.execute("SELECT id, session, radar_timestamp, x, y, yaw FROM keyframes ORDER BY id").fetchall()
    origin = world[rows[0][1]][rows[0][2]]
    est = {k: (x, y, yaw) for k, _, _, x, y, yaw in rows}
    truth = {k: compose(inverse(origin), world[s][t]) for k, s, t, _, _, _ in rows}
    session = {k: s for k, s, _, _, _, _ in rows}
    err = {k: math.hypot(est[k][0] - truth[k][0], est[k][1] - truth[k][1]) for k in est}
    for s in sorted(set(session.values())):
        e = [err[k] for k in err if session[k] == s]
        print(f"session {s}: {len(e)} keyframes, error vs world median {pct(e, .5):.3f} "
              f"p95 {pct(e, .95):.3f} max {max(e):.3f} m")
    edges = db.execute("SELECT kind, source, target, x, y, yaw FROM edges ORDER BY id").fetchall()
    bounds = [int(b) for b in sys.argv[2].split(",")] if len(sys.argv) == 3 else [len(edges)]
    lo = 0
    for step, hi in enumerate(bounds, 1):
        for kind in ("odometry", "loop_closure", "inter_session"):
            group = [e for e in edges[lo:hi] if e[0] == kind]
            if not group:
                continue
            length = along = yaw = 0.0
            for _, a, b, x, y, th in group:
                t = compose(inverse(truth[a]), truth[b])
                length += math.hypot(t[0], t[1])
                along += (x - t[0]) * math.copysign(1.0, t[0])
                yaw += wrap(th - t[2])
            print(f"  step {step:2d} {kind:13s} {len(group):5d} edges, {length / len(group):.2f} m each: "
                  f"scale {100 * along / max(length, 1e-9):+.3f} %, yaw {1e3 * math.degrees(yaw) / max(length, 1e-9):+.2f} mdeg/m")
        lo = hi


if __name__ == "__main__":
    main()
