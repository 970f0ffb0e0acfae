"""Per-axis errors of an odometry CSV against a dataset's gt (`gt/radar_odometry.csv`),
matched by source radar timestamp: bias (mean) and rms of x (forward), y (right) and yaw per
frame, and how many frames are off by more than 0.2 m in x. A systematic negative x bias
means the motion is underestimated (returns that move with the vehicle); a yaw bias turns
into heading drift. Usage:

    python3 scripts/odometry_axis_errors.py <dataset> <odometry.csv> [<gt dataset>]
"""

import csv
import math
import sys


def rows(path):
    with open(path) as f:
        return {int(r["source_radar_timestamp"]): r for r in csv.DictReader(f)}


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    gt = rows(f"{sys.argv[3] if len(sys.argv) == 4 else sys.argv[1]}/gt/radar_odometry.csv")
    est = rows(sys.argv[2])
    keys = [k for k in est if k in gt]
    if not keys:
        sys.exit(f"{sys.argv[2]}: no frame matches the gt")
    err = {
        "x_m": [float(est[k]["x"]) - float(gt[k]["x"]) for k in keys],
        "y_m": [float(est[k]["y"]) - float(gt[k]["y"]) for k in keys],
        "yaw_deg": [math.degrees(float(est[k]["yaw"]) - float(gt[k]["yaw"])) for k in keys],
    }
    n = len(keys)
    path = sum(math.hypot(float(gt[k]["x"]), float(gt[k]["y"])) for k in keys)
    print(f"{n} frames, {path:.0f} m of gt path")
    for axis, e in err.items():
        rms = math.sqrt(sum(v * v for v in e) / n)
        print(f"{axis:8s} bias {sum(e) / n:+.4f}  rms {rms:.4f}  sum {sum(e):+.2f}")
    big = [v for v in err["x_m"] if abs(v) > 0.2]
    print(f"frames with |x error| > 0.2 m: {len(big)} (sum {sum(big):+.2f} m)")


if __name__ == "__main__":
    main()
