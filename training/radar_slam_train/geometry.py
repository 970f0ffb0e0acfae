"""Differentiable dense pose estimation (Masking by Moving, thesis ch. 6, Algorithms 1-3).

For a pair (earlier E, later L) of Cartesian images (row i, col j: x = (c - i) res forward,
y = (j - c) res right), the later image is rotated by every candidate yaw, each rotation is
cross-correlated with E by FFT (both smoothed by a Gaussian, as the Rust matcher does), the
correlations are normalised (C = sum(E L_theta(. - t)) / (|E| |L_theta|), the Rust matcher's
definition) and a softmax at temperature `beta` over (yaw, translation) gives the pose as
its expectation (soft-argmax). The pose is T_{earlier,later} = (x, y, yaw), yaw positive
turning x towards y, as in gt/radar_odometry.csv.

The search is a window about a prior (like the Rust fast mode about the motion prior):
`half_shift_px` pixels and `half_yaw_steps` candidates each side.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.ndimage import map_coordinates


@dataclass(frozen=True)
class EstimatorConfig:
    resolution_m: float = 0.4
    yaw_step_rad: float = float(np.pi / 360)  # 0.5 deg, the Rust default
    half_yaw_steps: int = 6  # +-3 deg about the prior
    half_shift_px: int = 12  # +-4.8 m about the prior at 0.4 m/px
    beta: float = 400.0  # the Rust matcher's default
    smoothing_px: float = 1.0  # Gaussian std of each image (Rust: 0.4 m = 1 px at 0.4 m/px)


def rotate(img, theta):
    """img [W, W] -> the image rotated by yaw `theta` about the centre pixel: content at p
    moves to R(theta) p. Bilinear, zero outside."""
    w = img.shape[-1]
    c = float(w // 2)
    ii, jj = jnp.meshgrid(jnp.arange(w, dtype=jnp.float32), jnp.arange(w, dtype=jnp.float32), indexing="ij")
    x, y = c - ii, jj - c
    ct, st = jnp.cos(theta), jnp.sin(theta)
    xs = ct * x + st * y
    ys = -st * x + ct * y
    return map_coordinates(img, [c - xs, c + ys], order=1, mode="constant", cval=0.0)


def _fft_size(w: int) -> int:
    return int(2 ** int(np.ceil(np.log2(w))))


def correlation_window(e, l_rot, centre_ij, cfg: EstimatorConfig):
    """e [W, W], l_rot [K, W, W], centre_ij int [2] (the prior's pixel shift) ->
    normalised correlation [K, 2S+1, 2S+1] over shifts centre + (-S..S)."""
    w = e.shape[-1]
    f = _fft_size(w)
    fe = jnp.fft.rfft2(e, s=(f, f))
    fl = jnp.fft.rfft2(l_rot, s=(f, f))
    ky = jnp.fft.fftfreq(f)[:, None]
    kx = jnp.fft.rfftfreq(f)[None, :]
    g = jnp.exp(-2.0 * (np.pi**2) * (cfg.smoothing_px**2) * (kx**2 + ky**2))  # one Gaussian
    fe = fe * g
    fl = fl * g

    def energy(z):  # Parseval over the rfft half plane
        p = jnp.abs(z) ** 2
        full = 2.0 * jnp.sum(p, axis=(-2, -1)) - jnp.sum(p[..., :, 0], -1)
        if f % 2 == 0:
            full = full - jnp.sum(p[..., :, -1], -1)
        return full / (f * f)

    corr = jnp.fft.irfft2(fe[None] * jnp.conj(fl), s=(f, f))
    norm = jnp.sqrt(energy(fe) * energy(fl)) + 1e-12
    corr = corr / norm[:, None, None]
    s = cfg.half_shift_px
    tiled = jnp.concatenate([corr, corr], axis=1)
    tiled = jnp.concatenate([tiled, tiled], axis=2)
    start_i = jnp.mod(centre_ij[0] - s, f)
    start_j = jnp.mod(centre_ij[1] - s, f)
    k = corr.shape[0]
    return jax.lax.dynamic_slice(tiled, (0, start_i, start_j), (k, 2 * s + 1, 2 * s + 1))


def estimate_pose(e, l_, prior, cfg: EstimatorConfig):
    """Soft-argmax pose (x, y, yaw) of one pair e, l_ [W, W] about `prior` (x, y, yaw)."""
    res = cfg.resolution_m
    m = cfg.half_yaw_steps
    yaw0 = jnp.round(prior[2] / cfg.yaw_step_rad) * cfg.yaw_step_rad
    thetas = yaw0 + cfg.yaw_step_rad * jnp.arange(-m, m + 1, dtype=jnp.float32)
    l_rot = jax.vmap(lambda t: rotate(l_, t))(thetas)
    ci = jnp.round(-prior[0] / res).astype(jnp.int32)
    cj = jnp.round(prior[1] / res).astype(jnp.int32)
    corr = correlation_window(e, l_rot, jnp.stack([ci, cj]), cfg)
    s = cfg.half_shift_px
    z = cfg.beta * corr
    wts = jax.nn.softmax(z.reshape(-1)).reshape(corr.shape)
    offs = jnp.arange(-s, s + 1, dtype=jnp.float32)
    di = jnp.sum(wts * (ci + offs)[None, :, None])
    dj = jnp.sum(wts * (cj + offs)[None, None, :])
    yaw = jnp.sum(wts * thetas[:, None, None])
    return jnp.stack([-di * res, dj * res, yaw])


def estimate_poses(e, l_, priors, cfg: EstimatorConfig):
    """Batched: e, l_ [N, W, W], priors [N, 3] -> [N, 3]."""
    return jax.vmap(lambda a, b, p: estimate_pose(a, b, p, cfg))(e, l_, priors)


def pose_loss(pred, gt, yaw_weight: float = 1.0):
    """Mean over the batch of dx^2 + dy^2 (m^2) + yaw_weight * dyaw^2 (deg^2)."""
    d = pred - gt
    dyaw = jnp.rad2deg(jnp.arctan2(jnp.sin(d[:, 2]), jnp.cos(d[:, 2])))
    return jnp.mean(d[:, 0] ** 2 + d[:, 1] ** 2 + yaw_weight * dyaw**2)
