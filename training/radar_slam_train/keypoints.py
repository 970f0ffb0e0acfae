"""Under the Radar (thesis ch. 7, Algorithms 1-2): a keypoint U-Net trained through
differentiable point matching and weighted SVD, supervised by ground-truth odometry alone.

The network is the mask U-Net (:mod:`.unet`) with a head of 2 + D channels: `locations`
(logits), `scores` (logits) and `descriptors` (D raw channels), DESIGN.md section 5. All the
geometry is here, written to be exactly what radar-keypoints does at inference
(`crates/keypoints/src/learned.rs`, `matching.rs`):

- input: the SDK Cartesian image of the scan (radar-io `CartesianGrid`); pixel (row u,
  column v) is x = (c - u) res, y = (v - c) res with c = (W - 1) / 2;
- one keypoint per `cell_px` x `cell_px` cell (row-major cells; cells at the right and
  bottom edge are smaller when W is not a multiple): the softmax-weighted mean pixel of the
  cell's location logits;
- dense descriptors L2-normalised per pixel; a keypoint's descriptor is their bilinear
  sample, re-normalised; its score the bilinear sample of sigmoid(scores);
- Algorithm 1: each source keypoint's cosine similarity to the destination's dense
  descriptors in a disc of `search_radius_m` about where the prior puts it (Rust's
  `SearchRegion::Around`), softmax at `temperature`, the soft destination pixel the
  weighted mean; match weight 1/2 (d_s . d_d + 1) s_s s_d with d_d, s_d sampled there;
- Algorithm 2: weighted SVD (2-D Kabsch) of the matches gives T_dst_src;
- loss |t - t_gt| + alpha |R R_gt^T - I| (Frobenius), alpha = 10, both directions of each
  pair (later into earlier: T_{k-s,k}; earlier into later: its inverse);
- place embedding: per-channel max of the dense normalised descriptors, L2-normalised.

Rotation augmentation (the thesis rotates the training scans): the later scan of a training
pair is rotated about the sensor by a random whole number of azimuth rows, exactly (see
:class:`.data.PolarCache`), and its gt pose's yaw adjusted.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from . import export, unet
from .data import PolarCache
from .train import Task, fit, split_pairs


@dataclass
class KeypointTrainConfig:
    """Every setting of a keypoint training run (stored in the checkpoint and the model)."""

    data: list = field(default_factory=list)
    val: list = field(default_factory=list)  # held-out datasets; empty: last val_fraction of each
    val_fraction: float = 0.1
    val_pairs: int = 16
    resolution_m: float = 0.75
    width_px: int = 128  # +-48 m; a multiple of cell_px (16 x 16 cells: 256 keypoints)
    cell_px: int = 8
    descriptor_dim: int = 16
    channels: tuple = (8, 16, 32)
    max_gap: int = 2  # pairs (k - s, k), s = 1..max_gap
    steps: int = 300
    batch: int = 4
    lr: float = 1e-3
    # gradients scaled to at most this global norm before Adam (0: off); a pair matched at
    # the wrong peak otherwise gives a step large enough to kill every ReLU of a small
    # U-Net: its mask goes spatially constant (= raw power) and never recovers (keypoints:
    # off by default; the shipped keypoint model was trained with 1.0, see its card)
    clip_grad_norm: float = 0.0
    keep_best: bool = False  # export the parameters of the lowest validation loss, not the last
    lr_schedule: str = "constant"  # constant | cosine (decays lr to 0 over `steps`)
    seed: int = 0
    input_gain: float = 1.0  # first-layer weight scale at initialisation (unet.init_params)
    alpha: float = 10.0  # loss |t - t_gt| + alpha |R R_gt^T - I|
    temperature: float = 0.01  # descriptor softmax (radar-keypoints RegistrationConfig default)
    search_radius_m: float = 4.0  # the Rust registration's first search radius
    prior_std_m: float = 0.5
    prior_std_deg: float = 1.0
    rotate_deg: float = 180.0  # rotation augmentation of the later scan: uniform in +-rotate_deg
    # False: the score head is ablated (UtR's "without scores"): every keypoint weighs 1 in
    # matching and SVD, and the exported `scores` output is that constant
    scores: bool = True
    # weight of the place loss (0: off, UtR's pose loss alone): InfoNCE over the batch on the
    # max-pooled embeddings, each pair's two scans the positive, the other pairs' the negatives
    place_weight: float = 0.0
    place_temperature: float = 0.1
    checkpoint_every: int = 25
    val_every: int = 50
    trained_on: str = ""


# ---------------------------------------------------------------------------------------
# the network and its post-processing (what radar-keypoints computes from the ONNX outputs)


def init_params(cfg: KeypointTrainConfig):
    return unet.init_params(
        jax.random.PRNGKey(cfg.seed), 1, cfg.channels, out_channels=2 + cfg.descriptor_dim, input_gain=cfg.input_gain
    )


# the score logit of an ablated score head: sigmoid(20) = 1 - 2e-9, i.e. weight 1
ABLATED_SCORE_LOGIT = 20.0


def heads(params, x, levels: int):
    """x [N, 1, W, W] -> (locations [N, W, W], scores [N, W, W], descriptors [N, D, W, W]),
    the three ONNX outputs (logits, logits, raw)."""
    z = unet.logits(params, x, levels)
    return z[:, 0], z[:, 1], z[:, 2:]


def without_scores(params):
    """The same network with its score channel (head channel 1) constant at
    :data:`ABLATED_SCORE_LOGIT`: what a model trained with `scores = False` exports, so the
    Rust front end weighs every keypoint as training did."""
    w, b = jnp.asarray(params["head"]["w"]), jnp.asarray(params["head"]["b"])  # numpy or traced
    return {**params, "head": {"w": w.at[1].set(0.0), "b": b.at[1].set(ABLATED_SCORE_LOGIT)}}


def cell_keypoints(loc, cell: int):
    """loc [W, W] logits -> (u [K], v [K]) fractional pixels, one per cell, row-major cells."""
    w = loc.shape[-1]
    nc = -(-w // cell)
    p = nc * cell
    z = jnp.pad(loc, ((0, p - w), (0, p - w)), constant_values=-1e30)
    z = z.reshape(nc, cell, nc, cell).transpose(0, 2, 1, 3).reshape(nc * nc, cell * cell)
    prob = jax.nn.softmax(z, axis=-1)
    di = jnp.repeat(jnp.arange(cell, dtype=jnp.float32), cell)
    dj = jnp.tile(jnp.arange(cell, dtype=jnp.float32), cell)
    base = jnp.arange(nc, dtype=jnp.float32) * cell
    bu = jnp.repeat(base, nc)
    bv = jnp.tile(base, nc)
    return bu + prob @ di, bv + prob @ dj


def l2_normalise(x, axis):
    """x / |x| along `axis`, left as is where |x| <= 1e-12 (as Rust; finite gradients)."""
    n = jnp.sqrt(jnp.maximum(jnp.sum(x * x, axis=axis, keepdims=True), 1e-24))
    return x * jnp.where(n > 1e-12, 1.0 / n, 1.0)


def bilinear(maps, u, v):
    """maps [C, W, W] sampled at fractional pixels (u [K], v [K]) in [0, W - 1] -> [K, C]:
    the bilinear sample radar-keypoints takes (`bilinear_corner`), written as separable hat
    weights max(0, 1 - |u - i|) so it is two small matrix products (no gathers: XLA compiles
    and differentiates those slowly on a CPU)."""
    w = maps.shape[-1]
    grid = jnp.arange(w, dtype=jnp.float32)
    wu = jnp.maximum(0.0, 1.0 - jnp.abs(u[:, None] - grid[None]))  # [K, W]
    wv = jnp.maximum(0.0, 1.0 - jnp.abs(v[:, None] - grid[None]))
    return jnp.einsum("ki,cij,kj->kc", wu, maps, wv)


def frame(loc, score_logits, desc, cell: int):
    """One image's frame: dense normalised descriptors [D, W, W], score map [W, W] and the
    keypoints (u, v, scores [K], descriptors [K, D])."""
    dense = l2_normalise(desc, axis=0)
    smap = jax.nn.sigmoid(score_logits)
    u, v = cell_keypoints(loc, cell)
    s = bilinear(smap[None], u, v)[:, 0]
    d = l2_normalise(bilinear(dense, u, v), axis=1)
    return dense, smap, u, v, s, d


def embedding(dense):
    """The learned place embedding: per-channel max over the dense normalised descriptors,
    L2-normalised (radar-keypoints `max_pooled_embedding`)."""
    return l2_normalise(jnp.max(dense.reshape(dense.shape[0], -1), axis=1), axis=0)


# ---------------------------------------------------------------------------------------
# Algorithm 1 (soft matching) and Algorithm 2 (weighted SVD)


def _centre(w):
    return (w - 1) / 2.0


def pixel_to_metric(u, v, res, w):
    c = _centre(w)
    return (c - u) * res, (v - c) * res


def rot(yaw):
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.array([[c, -s], [s, c]])


def soft_match(src_xy, src_desc, src_score, dense, smap, prior, cfg: KeypointTrainConfig):
    """src_xy [K, 2] metres, src_desc [K, D], src_score [K]; destination maps; prior
    (x, y, yaw) = predicted T_dst_src. -> (destination points [K, 2] metres, weights [K])."""
    res, w = cfg.resolution_m, dense.shape[-1]
    c = _centre(w)
    q = src_xy @ rot(prior[2]).T + prior[:2]
    pu, pv = c - q[:, 0] / res, c + q[:, 1] / res
    r = cfg.search_radius_m / res
    ri = int(math.floor(r)) + 1
    offs = jnp.arange(-ri, ri + 1)
    oi = jnp.repeat(offs, offs.size)
    oj = jnp.tile(offs, offs.size)
    cu = jnp.round(pu).astype(jnp.int32)
    cv = jnp.round(pv).astype(jnp.int32)
    ii = cu[:, None] + oi[None]
    jj = cv[:, None] + oj[None]
    inside = (ii >= 0) & (ii < w) & (jj >= 0) & (jj < w)
    inside &= (ii - pu[:, None]) ** 2 + (jj - pv[:, None]) ** 2 <= r * r
    ic, jc = jnp.clip(ii, 0, w - 1), jnp.clip(jj, 0, w - 1)
    patch = dense[:, ic, jc]  # [D, K, M]
    sims = jnp.einsum("kd,dkm->km", src_desc, patch)
    z = jnp.where(inside, sims / cfg.temperature, -1e30)
    p = jax.nn.softmax(z, axis=-1)
    mu = jnp.sum(p * ii, axis=-1)
    mv = jnp.sum(p * jj, axis=-1)
    mu = jnp.clip(mu, 0.0, w - 1.0)
    mv = jnp.clip(mv, 0.0, w - 1.0)
    dd = l2_normalise(bilinear(dense, mu, mv), axis=1)
    sd = bilinear(smap[None], mu, mv)[:, 0]
    valid = jnp.any(inside, axis=-1)
    weight = 0.5 * (jnp.sum(src_desc * dd, axis=1) + 1.0) * src_score * sd * valid
    x, y = pixel_to_metric(mu, mv, res, w)
    return jnp.stack([x, y], axis=1), weight


def weighted_kabsch(src, dst, wts):
    """The weighted least-squares SE(2) T (x, y, yaw) with dst ~ R src + t."""
    wsum = jnp.sum(wts) + 1e-9
    ms = jnp.sum(wts[:, None] * src, 0) / wsum
    md = jnp.sum(wts[:, None] * dst, 0) / wsum
    a, b = src - ms, dst - md
    cos_s = jnp.sum(wts * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    sin_s = jnp.sum(wts * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    yaw = jnp.arctan2(sin_s, cos_s + 1e-12)
    t = md - rot(yaw) @ ms
    return jnp.stack([t[0], t[1], yaw])


def pose_error(pred, gt, alpha):
    """|t - t_gt| + alpha |R R_gt^T - I|_F for one pose (x, y, yaw)."""
    dt = jnp.sqrt(jnp.sum((pred[:2] - gt[:2]) ** 2) + 1e-12)
    d = pred[2] - gt[2]
    dr = jnp.sqrt(8.0 * jnp.sin(0.5 * d) ** 2 + 1e-12)  # |R(d) - I|_F = 2 sqrt(2) |sin(d / 2)|
    return dt + alpha * dr


def register(src_frame, dst_frame, prior, cfg: KeypointTrainConfig):
    """T_dst_src of two frames (as :func:`frame` returns them)."""
    _, _, u, v, s, d = src_frame
    dense, smap = dst_frame[0], dst_frame[1]
    x, y = pixel_to_metric(u, v, cfg.resolution_m, dense.shape[-1])
    src = jnp.stack([x, y], axis=1)
    dst, wts = soft_match(src, d, s, dense, smap, prior, cfg)
    return weighted_kabsch(src, dst, wts)


def place_loss(dense_e, dense_l, temperature: float):
    """InfoNCE of the place embeddings (:func:`embedding`) of a batch of pairs: scan i of the
    earlier images should be most similar to scan i of the later ones (the same place), both
    ways. dense_* [B, D, W, W] -> scalar (ln B when the embeddings cannot tell pairs apart)."""
    ze = jax.vmap(embedding)(dense_e)
    zl = jax.vmap(embedding)(dense_l)
    logits = ze @ zl.T / temperature
    idx = jnp.arange(logits.shape[0])
    fwd = -jnp.mean(jax.nn.log_softmax(logits, axis=1)[idx, idx])
    rev = -jnp.mean(jax.nn.log_softmax(logits, axis=0)[idx, idx])
    return 0.5 * (fwd + rev)


def make_loss(cfg: KeypointTrainConfig):
    levels = len(cfg.channels)

    def objective(params, e, l_, poses, prior_f, poses_inv, prior_r):
        """e, l_ [B, W, W]; poses [B, 3] = T_{e,l}; their inverses; priors of both."""
        n = e.shape[0]
        if not cfg.scores:
            params = without_scores(params)
        loc, sc, desc = heads(params, jnp.concatenate([e, l_])[:, None], levels)
        frames = jax.vmap(lambda a, b, c: frame(a, b, c, cfg.cell_px))(loc, sc, desc)
        fe = jax.tree_util.tree_map(lambda t: t[:n], frames)
        fl = jax.tree_util.tree_map(lambda t: t[n:], frames)

        def one(fe, fl, pose, pf, pinv, pr):
            fwd = pose_error(register(fl, fe, pf, cfg), pose, cfg.alpha)
            rev = pose_error(register(fe, fl, pr, cfg), pinv, cfg.alpha)
            return 0.5 * (fwd + rev)

        loss = jnp.mean(jax.vmap(one)(fe, fl, poses, prior_f, poses_inv, prior_r))
        if cfg.place_weight > 0:
            loss = loss + cfg.place_weight * place_loss(fe[0], fl[0], cfg.place_temperature)
        return loss

    def prior_loss(e, l_, poses, prior_f, poses_inv, prior_r):
        """The same loss of the priors themselves (what matching starts from)."""
        f = jax.vmap(lambda p, g: pose_error(p, g, cfg.alpha))
        return jnp.mean(0.5 * (f(prior_f, poses) + f(prior_r, poses_inv)))

    return objective, prior_loss


# ---------------------------------------------------------------------------------------
# batches


def inverse(poses: np.ndarray) -> np.ndarray:
    x, y, t = poses[:, 0], poses[:, 1], poses[:, 2]
    c, s = np.cos(t), np.sin(t)
    return np.stack([-c * x - s * y, s * x - c * y, -t], axis=1).astype(np.float32)


def noisy(poses: np.ndarray, cfg: KeypointTrainConfig, rng) -> np.ndarray:
    """gt plus a motion prior's error (Gaussian, clipped to 3 sigma)."""
    std = np.array([cfg.prior_std_m, cfg.prior_std_m, np.deg2rad(cfg.prior_std_deg)])
    noise = np.clip(rng.normal(size=poses.shape), -3, 3) * std
    return (poses + noise).astype(np.float32)


def make_batch(cache: PolarCache, pairs, cfg: KeypointTrainConfig, seed_key, rotate: bool):
    """(e, l, T_{e,l}, prior, T_{l,e}, prior) with the later scans rotated when `rotate`."""
    rng = np.random.default_rng(seed_key)
    e, l_, poses = [], [], []
    for p in pairs:
        roll = 0
        step = cache.row_step(p.dataset, p.later)
        if rotate and cfg.rotate_deg > 0:
            m = int(round(np.deg2rad(cfg.rotate_deg) / step))
            roll = int(rng.integers(-m, m + 1))
        e.append(cache.image(p.dataset, p.earlier))
        l_.append(cache.image(p.dataset, p.later, roll))
        x, y, yaw = p.pose
        yaw = math.atan2(math.sin(yaw - roll * step), math.cos(yaw - roll * step))
        poses.append((x, y, yaw))
    poses = np.array(poses, np.float32)
    inv = inverse(poses)
    return (np.stack(e), np.stack(l_), poses, noisy(poses, cfg, rng), inv, noisy(inv, cfg, rng))


# ---------------------------------------------------------------------------------------
# training and export


def metadata(cfg: KeypointTrainConfig, trained_on: str, extra: dict | None = None) -> dict:
    meta = {
        "radar_slam.kind": "keypoints",
        "resolution_m": repr(float(cfg.resolution_m)),
        "width_px": str(cfg.width_px),
        "representation": "cartesian",
        "cell_px": str(cfg.cell_px),
        "descriptor_dim": str(cfg.descriptor_dim),
        "trained_on": trained_on,
        "seed": str(cfg.seed),
        "supervision": "pose",
        "channels": ",".join(str(c) for c in cfg.channels),
        "training_steps": str(cfg.steps),
        "alpha": repr(float(cfg.alpha)),
        "temperature": repr(float(cfg.temperature)),
        "rotate_deg": repr(float(cfg.rotate_deg)),
        "scores": "learned" if cfg.scores else "ablated",
        "place_weight": repr(float(cfg.place_weight)),
    }
    meta.update(extra or {})
    return meta


def train_keypoints(cfg: KeypointTrainConfig, out: str, checkpoint: str | None = None, resume: bool = True):
    """Trains the keypoint network (the shared loop of :func:`.train.fit`: progress,
    validation, checkpoints, exact resume) and exports `out`. Returns (history, params)."""
    if cfg.width_px < 2 * cfg.cell_px or cfg.cell_px < 1 or cfg.descriptor_dim < 1:
        raise ValueError(f"width {cfg.width_px}, cell {cfg.cell_px}, D {cfg.descriptor_dim}: need width >= 2 cells, D >= 1")
    datasets, train_pairs, val_pairs = split_pairs(cfg)
    cache = PolarCache(datasets, cfg.resolution_m, cfg.width_px, capacity=1024)
    objective, prior_loss = make_loss(cfg)

    def export_fn(params, history, final_val):
        names = ", ".join(os.path.basename(os.path.normpath(p)) for p in cfg.data)
        meta = metadata(
            cfg,
            cfg.trained_on or f"{len(train_pairs)} scan pairs of {names} (pose supervision, Under the Radar)",
            {
                "val_loss": "" if final_val is None else f"{final_val:.6g}",
                "val_loss_prior": "" if history["val_raw"] is None else f"{history['val_raw']:.6g}",
            },
        )
        if not cfg.scores:
            params = jax.device_get(without_scores(params))
        return export.keypoint_model(params, cfg.channels, cfg.width_px, cfg.descriptor_dim, meta)

    task = Task(
        describe=f"a keypoint network (Under the Radar, channels {list(cfg.channels)}, cells {cfg.cell_px} px, D {cfg.descriptor_dim})",
        params=init_params(cfg),
        objective=objective,
        batch=lambda pairs, step: make_batch(cache, pairs, cfg, [cfg.seed, step], rotate=True),
        val_batch=lambda chunk, i: make_batch(cache, chunk, cfg, [cfg.seed, 10**9 + i], rotate=False),
        val_loss=objective,
        export=export_fn,
        baseline=prior_loss,
        baseline_name="motion prior (gt + noise)",
    )
    return fit(task, cfg, train_pairs, val_pairs, out, checkpoint, resume)


# ---------------------------------------------------------------------------------------
# numpy post-processing of ONNX outputs, as radar-keypoints does it (for the reference)


def postprocess_numpy(loc: np.ndarray, sc: np.ndarray, desc: np.ndarray, cell: int):
    """ONNX outputs of one image (loc, sc [W, W]; desc [D, W, W]) -> (pixels [K, 2], scores
    [K], descriptors [K, D], embedding [D]) in float64, every cell, row-major (Rust
    `postprocess` with `max_keypoints = None`)."""
    w = loc.shape[-1]
    dense = desc.astype(np.float64)
    n = np.sqrt((dense**2).sum(0, keepdims=True))
    dense = dense / np.where(n > 1e-12, n, 1.0)
    smap = 1.0 / (1.0 + np.exp(-sc.astype(np.float64)))
    pix, scores, descs = [], [], []
    for ci in range(0, w, cell):
        for cj in range(0, w, cell):
            z = loc[ci : ci + cell, cj : cj + cell].astype(np.float64)
            e = np.exp(z - z.max())
            ii, jj = np.meshgrid(np.arange(ci, ci + z.shape[0]), np.arange(cj, cj + z.shape[1]), indexing="ij")
            u, v = (e * ii).sum() / e.sum(), (e * jj).sum() / e.sum()
            i, j = min(int(math.floor(u)), w - 2), min(int(math.floor(v)), w - 2)
            fu, fv = u - i, v - j
            wts = [(i, j, (1 - fu) * (1 - fv)), (i, j + 1, (1 - fu) * fv), (i + 1, j, fu * (1 - fv)), (i + 1, j + 1, fu * fv)]
            s = sum(wt * smap[a, b] for a, b, wt in wts)
            d = sum(wt * dense[:, a, b] for a, b, wt in wts)
            nd = np.sqrt((d**2).sum())
            pix.append((u, v))
            scores.append(s)
            descs.append(d / nd if nd > 1e-12 else d)
    emb = dense.reshape(dense.shape[0], -1).max(1)
    emb = emb / max(np.sqrt((emb**2).sum()), 1e-12)
    return np.array(pix), np.array(scores), np.array(descs), emb
