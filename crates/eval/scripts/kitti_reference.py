#!/usr/bin/env python3
"""Independent reference for radar-eval's KITTI drift and ATE (numpy, 4x4 SE(3) matrices).

Follows the KITTI devkit / pyboreas code path literally: trajectory distances, the first
frame strictly beyond `len`, `E = inv(dEST) * dGT`, rotation error acos((trace - 1) / 2),
pooled averages. The estimate is the ground truth perturbed deterministically exactly as in
crates/eval/tests/real_gt.rs:

    x' = 1.01 x,  y' = y + 0.002 cos(0.1 k),  yaw' = yaw + 0.0003 sin(0.05 k)   (row k)

Usage: python kitti_reference.py ../../../shared/data/oxford/full_seq_1/gt/radar_odometry.csv
"""
import csv
import sys

import numpy as np


def se3(x, y, yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[0, 3], T[1, 3] = x, y
    return T


def chain(rel):
    out = [np.eye(4)]
    for r in rel:
        out.append(out[-1] @ r)
    return out


def drift(gt, est, step=4, lengths=range(100, 900, 100)):
    dist = [0.0]
    for i in range(1, len(gt)):
        dist.append(dist[-1] + np.linalg.norm(gt[i][:3, 3] - gt[i - 1][:3, 3]))
    errs = []
    for first in range(0, len(gt), step):
        for length in lengths:
            last = next((i for i in range(first, len(dist)) if dist[i] > dist[first] + length), -1)
            if last == -1:
                continue
            d_gt = np.linalg.inv(gt[first]) @ gt[last]
            d_est = np.linalg.inv(est[first]) @ est[last]
            e = np.linalg.inv(d_est) @ d_gt
            r = np.arccos(max(min(0.5 * (np.trace(e[:3, :3]) - 1.0), 1.0), -1.0))
            t = np.linalg.norm(e[:3, 3])
            errs.append((length, t / length, r / length))
    errs = np.array(errs)
    return len(errs), errs[:, 1].mean() * 100, np.degrees(errs[:, 2].mean()) * 100


def ate(gt, est):
    g = np.array([p[:2, 3] for p in gt])
    e = np.array([p[:2, 3] for p in est])
    gc, ec = g - g.mean(0), e - e.mean(0)
    # Umeyama without scale in 2D via SVD
    u, _, vt = np.linalg.svd(gc.T @ ec)
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt))])
    r = u @ d @ vt
    t = g.mean(0) - r @ e.mean(0)
    aligned = e @ r.T + t
    return np.sqrt(np.mean(np.sum((g - aligned) ** 2, axis=1)))


def main(path):
    rows = list(csv.DictReader(open(path)))
    gt_rel, est_rel = [], []
    for k, row in enumerate(rows):
        x, y, yaw = float(row["x"]), float(row["y"]), float(row["yaw"])
        gt_rel.append(se3(x, y, yaw))
        est_rel.append(se3(1.01 * x, y + 0.002 * np.cos(0.1 * k), yaw + 0.0003 * np.sin(0.05 * k)))
    gt, est = chain(gt_rel), chain(est_rel)
    n, t, r = drift(gt, est)
    print(f"segments {n} translation_pct {t:.12f} rotation_deg_per_100m {r:.12f}")
    print(f"ate_rmse_m {ate(gt, est):.12f}")


if __name__ == "__main__":
    main(sys.argv[1])
