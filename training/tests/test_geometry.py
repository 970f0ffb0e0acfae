"""The differentiable pose estimator recovers known poses, in the gt convention."""

import os

import jax
import numpy as np
from jax.scipy.ndimage import map_coordinates

from radar_slam_train.data import Dataset, ScanCache
from radar_slam_train.geometry import EstimatorConfig, estimate_poses


def later_image(earlier, pose, res):
    """The scan a radar at `pose` (T_earlier_later = x, y, yaw) sees: L(q) = E(R q + t)."""
    w = earlier.shape[0]
    c = w // 2
    ii, jj = np.meshgrid(np.arange(w), np.arange(w), indexing="ij")
    x, y = (c - ii) * res, (jj - c) * res
    ct, st = np.cos(pose[2]), np.sin(pose[2])
    xe = ct * x - st * y + pose[0]
    ye = st * x + ct * y + pose[1]
    return np.asarray(map_coordinates(earlier, [c - xe / res, c + ye / res], order=1, cval=0.0))


def test_recovers_a_known_pose_on_a_real_scan(tiny):
    d = Dataset(tiny)
    e = ScanCache([d], 0.4, 251).image(0, 0)
    cfg = EstimatorConfig()
    truths = np.array([[2.3, -0.6, np.deg2rad(1.5)], [-1.1, 1.7, np.deg2rad(-2.0)]], np.float32)
    l_ = np.stack([later_image(e, p, 0.4) for p in truths])
    priors = truths + np.array([0.9, -0.7, np.deg2rad(1.0)], np.float32)
    est = np.asarray(jax.jit(lambda a, b, p: estimate_poses(a, b, p, cfg))(np.stack([e, e]), l_, priors))
    assert np.abs(est[:, :2] - truths[:, :2]).max() < 0.1
    assert np.abs(np.rad2deg(est[:, 2] - truths[:, 2])).max() < 0.2


def test_real_pairs_move_forward_with_the_right_yaw_sign(tiny):
    d = Dataset(tiny)
    pairs = d.pairs(1)[:4]
    e, l_, poses = ScanCache([d], 0.4, 251).batch(pairs)
    est = np.asarray(estimate_poses(e, l_, poses + np.float32([0.5, 0.5, 0.01]), EstimatorConfig()))
    assert np.all(np.abs(est[:, 0] - poses[:, 0]) < 0.6)  # raw power is biased towards 0
    assert np.all(np.abs(est[:, 1] - poses[:, 1]) < 0.2)
    assert np.all(np.sign(est[:, 2]) == np.sign(poses[:, 2]))
