"""Localisation error relative to the map, for the runs of scripts/maps_measure.sh.

The error against the simulator's world frame includes the map's own error (its keyframes
come from one SLAM drive without loop closure, so they drift with distance). This takes that
out: for each localised scan, the world error minus the world error of the nearest map
keyframe. Needs `radar-slam map export <out>/w<seed>/map.db -o <out>/w<seed>/export` first
(the script does it with $RADAR_SLAM, default target/debug/radar-slam).

    python3 scripts/maps_relative_error.py <out dir>
"""
import csv, glob, math, os, subprocess, sys

out = sys.argv[1]
binary = os.environ.get("RADAR_SLAM", "target/debug/radar-slam")


def world(path):
    return {int(r["radar_timestamp"]): (float(r["x"]), float(r["y"]), float(r["yaw"]))
            for r in csv.DictReader(open(path))}


def to_frame(origin, p):
    dx, dy = p[0] - origin[0], p[1] - origin[1]
    c, s = math.cos(-origin[2]), math.sin(-origin[2])
    return (c * dx - s * dy, s * dx + c * dy)


def pct(v, q):
    v = sorted(v)
    return v[round((len(v) - 1) * q)] if v else float("nan")


for d in sorted(glob.glob(os.path.join(out, "w*"))):
    subprocess.run([binary, "map", "export", f"{d}/map.db", "-o", f"{d}/export"],
                   check=True, stdout=subprocess.DEVNULL)
    wm = world(f"{d}/map/gt/world_poses.csv")
    origin = wm[min(wm)]
    kfs = []
    for r in csv.DictReader(open(f"{d}/export/keyframes.csv")):
        t = to_frame(origin, wm[int(r["radar_timestamp"])])
        x, y = float(r["x"]), float(r["y"])
        kfs.append((x, y, x - t[0], y - t[1]))
    map_err = [math.hypot(k[2], k[3]) for k in kfs]
    print(f"{d}: map keyframes vs world: median {pct(map_err, .5):.3f} m, max {max(map_err):.3f} m")
    for q in ("same", "partway", "reversed"):
        wq = world(f"{d}/{q}/gt/world_poses.csv")
        rel, absolute = [], []
        for r in csv.DictReader(open(f"{d}/loc_{q}/poses_map.csv")):
            if r["localised"] != "1":
                continue
            x, y = float(r["x"]), float(r["y"])
            t = to_frame(origin, wq[int(r["radar_timestamp"])])
            k = min(kfs, key=lambda k: (k[0] - x) ** 2 + (k[1] - y) ** 2)
            absolute.append(math.hypot(x - t[0], y - t[1]))
            rel.append(math.hypot(x - t[0] - k[2], y - t[1] - k[3]))
        print(f"  {q:9s}: vs world median {pct(absolute, .5):.3f} m p95 {pct(absolute, .95):.3f} m; "
              f"relative to the map median {pct(rel, .5):.3f} m p95 {pct(rel, .95):.3f} m max {max(rel):.3f} m")
