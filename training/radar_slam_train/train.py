"""Training of the mask U-Net: pose-supervised (Masking by Moving) or directly supervised on
the simulator's static-structure labels (the baseline), with periodic checkpoints, exact
resume after an interruption, a validation loss on held-out pairs and ONNX export.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import optax

from . import export, unet
from .data import DataError, Dataset, ScanCache, iterate_pairs
from .geometry import EstimatorConfig, estimate_poses, pose_loss


@dataclass
class MaskTrainConfig:
    """Every setting of a mask training run (stored in the checkpoint and the model)."""

    data: list = field(default_factory=list)
    val: list = field(default_factory=list)  # held-out datasets; empty: last val_fraction of each
    val_fraction: float = 0.1
    val_pairs: int = 16
    resolution_m: float = 0.4
    width_px: int = 251  # the dense odometry's grid: 2 round(50 / 0.4) + 1
    min_range_m: float = 6.0  # the dense odometry's default (`DenseOdometryConfig::min_range_m`)
    # what the mask multiplies: "raw" power, or "classical" (the k-strongest mask's image, the
    # odometry's default front end: the network still sees the power, and only removes
    # returns the hand-made mask kept)
    gates: str = "raw"
    k_strongest: int = 40  # with gates = classical (radar-odom's default k)
    peak_window_bins: int = 0  # with gates = classical: each return's peak only (radar-odom's option)
    dual: bool = False
    channels: tuple = (8, 16, 32)
    input_gain: float = 1.0  # first-layer weight scale at initialisation (unet.init_params)
    stem: int = 1  # > 1: the U-Net runs on the input max-pooled stem x stem (1/stem^2 the cost)
    supervision: str = "pose"  # pose | labels
    max_gap: int = 4  # pairs (k - s, k), s = 1..max_gap (the odometry's keyframe spacing)
    steps: int = 300
    batch: int = 4
    lr: float = 1e-3
    # gradients scaled to at most this global norm before Adam (0: off); a pair matched at
    # the wrong peak otherwise gives a step large enough to kill every ReLU of a small
    # U-Net: its mask goes spatially constant (= raw power) and never recovers
    clip_grad_norm: float = 1.0
    keep_best: bool = False  # export the parameters of the lowest validation loss, not the last
    lr_schedule: str = "constant"  # constant | cosine (decays lr to 0 over `steps`)
    seed: int = 0
    yaw_weight: float = 1.0  # loss: dx^2 + dy^2 [m^2] + yaw_weight dyaw^2 [deg^2]
    prior_std_m: float = 0.5
    prior_std_deg: float = 0.5
    checkpoint_every: int = 25
    val_every: int = 50
    half_shift_px: int = 12
    half_yaw_steps: int = 6
    beta: float = 400.0
    trained_on: str = ""  # the model's trained_on line; empty: pairs and dataset names
    cache_dir: str = ""  # optional disk cache of converted images (not part of the result)


def estimator(cfg: MaskTrainConfig) -> EstimatorConfig:
    return EstimatorConfig(
        resolution_m=cfg.resolution_m,
        half_shift_px=cfg.half_shift_px,
        half_yaw_steps=cfg.half_yaw_steps,
        beta=cfg.beta,
        smoothing_px=max(0.4 / cfg.resolution_m, 0.85),
    )


def split_pairs(cfg):
    """(train datasets + val datasets, train pairs, val pairs)."""
    train_ds = [Dataset(p) for p in cfg.data]
    val_ds = [Dataset(p) for p in cfg.val]
    datasets = train_ds + val_ds
    train, val = [], []
    for i, d in enumerate(train_ds):
        pairs = d.pairs(cfg.max_gap, i)
        if not pairs:
            raise DataError(f"{d.root}: no scan pairs with ground truth (gt/radar_odometry.csv)")
        if cfg.val:
            train += pairs
        else:
            cut = int(len(d) * (1 - cfg.val_fraction))
            train += [p for p in pairs if p.later < cut]
            val += [p for p in pairs if p.earlier >= cut]
    for j, d in enumerate(val_ds):
        val += d.pairs(1, len(train_ds) + j)
    if not train:
        raise DataError("no training pairs")
    if getattr(cfg, "supervision", "pose") == "labels":
        for d in datasets:
            if not d.has_labels:
                raise DataError(f"{d.root}: --supervision labels needs labels/ (radar-slam simulate --labels)")
    # a fixed, spread-out subset of the held-out pairs
    if len(val) > cfg.val_pairs:
        idx = np.linspace(0, len(val) - 1, cfg.val_pairs).round().astype(int)
        val = [val[i] for i in idx]
    return datasets, train, val


def priors_for(poses: np.ndarray, cfg: MaskTrainConfig, seed_key) -> np.ndarray:
    """The search window's centre: gt plus Gaussian noise (a motion prior's error)."""
    rng = np.random.default_rng(seed_key)
    noise = rng.normal(size=poses.shape) * np.array(
        [cfg.prior_std_m, cfg.prior_std_m, np.deg2rad(cfg.prior_std_deg)]
    )
    lim = np.array([0.5 * cfg.half_shift_px * cfg.resolution_m] * 2 + [np.deg2rad(0.25 * cfg.half_yaw_steps)])
    return (poses + np.clip(noise, -lim, lim)).astype(np.float32)


def masked_pair(params, e, l_, cfg: MaskTrainConfig):
    """Applies the mask as the Rust odometry does: single input masks each image alone,
    dual input masks the pair (earlier, later) together; with gates = classical, e and l are
    [B, 2, W, W] (power, classical image): the mask of the power multiplies the classical
    image. Returns (masked e, masked l, logits)."""
    levels = len(cfg.channels)
    n = e.shape[0]
    if cfg.gates == "classical":
        z = unet.logits(params, jnp.concatenate([e[:, 0], l_[:, 0]])[:, None], levels, cfg.stem)
        m = jax.nn.sigmoid(z[:, 0])
        return e[:, 1] * m[:n], l_[:, 1] * m[n:], jnp.concatenate([z[:n], z[n:]], axis=1)
    if cfg.dual:
        z = unet.logits(params, jnp.stack([e, l_], axis=1), levels, cfg.stem)
        m = jax.nn.sigmoid(z)
        return e * m[:, 0], l_ * m[:, 1], z
    z = unet.logits(params, jnp.concatenate([e, l_])[:, None], levels, cfg.stem)
    m = jax.nn.sigmoid(z[:, 0])
    return e * m[:n], l_ * m[n:], jnp.concatenate([z[:n], z[n:]], axis=1)


def make_loss(cfg: MaskTrainConfig):
    est = estimator(cfg)
    disk = None

    def pose_objective(params, e, l_, poses, priors):
        em, lm, _ = masked_pair(params, e, l_, cfg)
        return pose_loss(estimate_poses(em, lm, priors, est), poses, cfg.yaw_weight)

    def label_objective(params, e, l_, le, ll):
        nonlocal disk
        w = cfg.width_px
        c = w // 2
        ii, jj = np.meshgrid(np.arange(w), np.arange(w), indexing="ij")
        disk = jnp.asarray(((ii - c) ** 2 + (jj - c) ** 2 <= c * c).astype(np.float32))
        _, _, z = masked_pair(params, e, l_, cfg)
        target = jnp.stack([le, ll], axis=1)
        bce = optax.sigmoid_binary_cross_entropy(z, target)
        return jnp.sum(bce * disk) / (jnp.sum(disk) * z.shape[0] * z.shape[1])

    return pose_objective, label_objective


def _flatten(tree, prefix):
    leaves = jax.tree_util.tree_leaves(tree)
    return {f"{prefix}{i}": np.asarray(v) for i, v in enumerate(leaves)}


def _unflatten(template, arrays, prefix):
    treedef = jax.tree_util.tree_structure(template)
    n = treedef.num_leaves
    return jax.tree_util.tree_unflatten(treedef, [jnp.asarray(arrays[f"{prefix}{i}"]) for i in range(n)])


def save_checkpoint(path, params, opt_state, step, cfg, history, best_params=None):
    tmp = path + ".tmp.npz"
    np.savez(
        tmp,
        step=np.array(step),
        config=np.array(json.dumps(asdict(cfg))),
        history=np.array(json.dumps(history)),
        **_flatten(params, "p"),
        **_flatten(opt_state, "o"),
        **({} if best_params is None else _flatten(best_params, "b")),
    )
    os.replace(tmp, path)


def _comparable(d):
    d = dict(d)
    if d.get("lr_schedule", "constant") == "constant":
        d.pop("steps", None)  # a constant-lr run may be resumed to go on longer
    d.pop("cache_dir", None)
    d.pop("trained_on", None)
    return json.loads(json.dumps(d))  # tuples and lists alike


class Progress:
    """A progress bar on a terminal (steps/s, ETA), plain log lines otherwise."""

    def __init__(self, total, start, every=10):
        self.total, self.start, self.every = total, start, every
        self.t0 = time.time()
        self.tty = sys.stderr.isatty()

    def update(self, step, loss):
        done = step + 1 - self.start
        rate = done / max(time.time() - self.t0, 1e-9)
        eta = (self.total - step - 1) / max(rate, 1e-9)
        line = f"step {step + 1}/{self.total}  loss {loss:.4f}  {rate:.2f} steps/s  ETA {eta:.0f} s"
        if self.tty:
            frac = (step + 1) / self.total
            bar = "#" * int(30 * frac)
            print(f"\r[{bar:<30}] {line}", end="", file=sys.stderr, flush=True)
        elif (step + 1) % self.every == 0 or step + 1 == self.total:
            print(line, file=sys.stderr, flush=True)

    def log(self, msg):
        print(("\n" if self.tty else "") + msg, file=sys.stderr, flush=True)


@dataclass
class Task:
    """What one kind of training run (mask or keypoints) plugs into :func:`fit`, the shared
    loop (progress, validation, checkpoints, exact resume, export)."""

    describe: str  # the first log line, after "training "
    params: object  # initial parameters (a pytree)
    objective: object  # (params, *batch) -> scalar loss, traceable by jax
    batch: object  # (pairs, step) -> tuple of arrays for `objective`
    val_batch: object  # (pairs, chunk index) -> tuple of arrays for `val_loss`
    val_loss: object  # (params, *val batch) -> scalar, traceable
    export: object  # (params, history, final val loss) -> onnx.ModelProto
    baseline: object = None  # (*val batch) -> scalar: the reference validation loss, or None
    baseline_name: str = "raw power"


def fit(task: Task, cfg, train_pairs, val_pairs, out: str, checkpoint: str | None = None, resume: bool = True):
    """Trains `task` with `cfg`'s seed, steps, batch, lr, val_every and checkpoint_every;
    checkpoints to `checkpoint` (default `<out>.ckpt.npz`), resumes from it when present
    (same settings required: the same batches follow, so the result equals an uninterrupted
    run's), and exports `out` (ONNX): the last parameters, or with `cfg.keep_best` those of
    the lowest validation loss (kept in the checkpoint too). Returns (history, params)."""
    checkpoint = checkpoint or out + ".ckpt.npz"
    params = task.params
    if cfg.lr_schedule not in ("constant", "cosine"):
        raise ValueError(f"lr schedule {cfg.lr_schedule!r}: expected constant or cosine")
    opt = optax.adam(optax.cosine_decay_schedule(cfg.lr, cfg.steps) if cfg.lr_schedule == "cosine" else cfg.lr)
    if cfg.clip_grad_norm > 0:
        opt = optax.chain(optax.clip_by_global_norm(cfg.clip_grad_norm), opt)
    opt_state = opt.init(params)
    start = 0
    history = {"train": [], "val": [], "val_raw": None, "seconds": 0.0, "best": None}
    best_params = None  # with cfg.keep_best: the parameters of history["best"] = [step, val]
    if resume and os.path.isfile(checkpoint):
        ck = np.load(checkpoint)
        saved = json.loads(str(ck["config"]))
        if _comparable(saved) != _comparable(asdict(cfg)):
            raise ValueError(f"{checkpoint}: saved with other settings; remove it or use the same ones")
        params = _unflatten(params, ck, "p")
        opt_state = _unflatten(opt_state, ck, "o")
        start = int(ck["step"])
        history = json.loads(str(ck["history"]))
        if history.get("best") is not None:
            best_params = _unflatten(params, ck, "b")

    @jax.jit
    def step_fn(params, opt_state, *batch):
        loss, grads = jax.value_and_grad(task.objective)(params, *batch)
        updates, opt_state = opt.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, loss

    val_jit = jax.jit(task.val_loss)
    base_jit = jax.jit(task.baseline) if task.baseline is not None else None

    def validate(fn):
        if not val_pairs:
            return None
        total = 0.0
        for i in range(0, len(val_pairs), cfg.batch):
            chunk = val_pairs[i : i + cfg.batch]
            total += float(fn(*task.val_batch(chunk, i))) * len(chunk)
        return total / len(val_pairs)

    prog = Progress(cfg.steps, start)
    prog.log(
        f"training {task.describe} ({unet.count(params)} parameters) on {len(train_pairs)} pairs, "
        f"{len(val_pairs)} held out; steps {start}..{cfg.steps}, checkpoint {checkpoint}"
    )
    if history["val_raw"] is None and val_pairs and base_jit is not None:
        history["val_raw"] = validate(base_jit)
        prog.log(f"validation pose loss with the {task.baseline_name}: {history['val_raw']:.4f}")
    base = "" if history["val_raw"] is None else f" ({task.baseline_name} {history['val_raw']:.4f})"
    t0 = time.time()
    seconds0 = history["seconds"]
    for step, pairs in iterate_pairs(train_pairs, cfg.seed, start, cfg.batch):
        if step >= cfg.steps:
            break
        params, opt_state, loss = step_fn(params, opt_state, *task.batch(pairs, step))
        history["train"].append([step + 1, float(loss)])
        prog.update(step, float(loss))
        done = step + 1
        if done % cfg.val_every == 0 or done == cfg.steps:
            v = validate(lambda *b: val_jit(params, *b))
            if v is not None:
                history["val"].append([done, v])
                prog.log(f"step {done}: validation pose loss {v:.4f}{base}")
                if cfg.keep_best and (history.get("best") is None or v < history["best"][1]):
                    history["best"] = [done, v]
                    best_params = params
        if done % cfg.checkpoint_every == 0 or done == cfg.steps:
            history["seconds"] = seconds0 + time.time() - t0
            save_checkpoint(checkpoint, params, opt_state, done, cfg, history, best_params)
    history["seconds"] = seconds0 + time.time() - t0
    final_val = history["val"][-1][1] if history["val"] else None
    if cfg.keep_best and best_params is not None:
        params = best_params
        final_val = history["best"][1]
        prog.log(f"keeping step {history['best'][0]}'s parameters (lowest validation loss {final_val:.4f})")
    model = task.export(jax.device_get(params), history, final_val)
    export.save(model, out)
    prog.log(f"wrote {out} ({os.path.getsize(out)} bytes) after {history['seconds']:.0f} s of training")
    return history, params


def train_mask(cfg: MaskTrainConfig, out: str, checkpoint: str | None = None, resume: bool = True):
    """Trains, checkpointing to `checkpoint` (default `<out>.ckpt.npz`), resuming from it when
    present, and exports `out` (ONNX). Returns (history, params)."""
    datasets, train_pairs, val_pairs = split_pairs(cfg)
    labels = cfg.supervision == "labels"
    if cfg.supervision not in ("pose", "labels"):
        raise ValueError(f"supervision {cfg.supervision!r}: expected pose or labels")
    if cfg.gates not in ("raw", "classical"):
        raise ValueError(f"gates {cfg.gates!r}: expected raw or classical")
    if cfg.gates == "classical" and (cfg.k_strongest <= 0 or cfg.dual or cfg.supervision != "pose"):
        raise ValueError("gates = classical needs k_strongest > 0, a single-input mask and pose supervision")
    k = cfg.k_strongest if cfg.gates == "classical" else 0
    cache = ScanCache(datasets, cfg.resolution_m, cfg.width_px, capacity=max(64, 4 * cfg.batch), min_range_m=cfg.min_range_m, disk_dir=cfg.cache_dir or None, k_strongest=k, peak_window_bins=cfg.peak_window_bins if k else 0)
    c_in = 2 if cfg.dual else 1
    pose_obj, label_obj = make_loss(cfg)
    est = estimator(cfg)

    def batch(pairs, step):
        if labels:
            e, l_, _, le, ll = cache.batch(pairs, labels=True)
            return e, l_, le, ll
        e, l_, poses = cache.batch(pairs)
        return e, l_, poses, priors_for(poses, cfg, [cfg.seed, step])

    def val_batch(chunk, i):
        e, l_, poses = cache.batch(chunk)
        return e, l_, poses, priors_for(poses, cfg, [cfg.seed, 10**9 + i])

    def raw_pose(e, l_, poses, priors):
        if k > 0:  # the classical image without the learned gate
            e, l_ = e[:, 1], l_[:, 1]
        return pose_loss(estimate_poses(e, l_, priors, est), poses, cfg.yaw_weight)

    def export_fn(params, history, final_val):
        names = ", ".join(os.path.basename(os.path.normpath(p)) for p in cfg.data)
        meta = {
            "radar_slam.kind": "mask",
            "resolution_m": repr(float(cfg.resolution_m)),
            "width_px": str(cfg.width_px),
            "representation": "cartesian",
            "trained_on": cfg.trained_on or f"{len(train_pairs)} scan pairs of {names} ({cfg.supervision} supervision)",
            "seed": str(cfg.seed),
            "supervision": cfg.supervision,
            "inputs": "dual" if cfg.dual else "single",
            "gates": cfg.gates,
            **({"k_strongest": str(cfg.k_strongest), "peak_window_bins": str(cfg.peak_window_bins)} if cfg.gates == "classical" else {}),
            "min_range_m": repr(float(cfg.min_range_m)),
            "channels": ",".join(str(c) for c in cfg.channels),
            "stem": str(cfg.stem),
            "training_steps": str(cfg.steps),
            "val_loss": "" if final_val is None else f"{final_val:.6g}",
            "val_loss_raw": "" if history["val_raw"] is None else f"{history['val_raw']:.6g}",
        }
        return export.mask_model(params, c_in, cfg.channels, cfg.width_px, meta, cfg.stem)

    task = Task(
        describe=f"a {'dual' if cfg.dual else 'single'}-input mask ({cfg.supervision} supervision, channels {list(cfg.channels)})",
        params=unet.init_params(jax.random.PRNGKey(cfg.seed), c_in, cfg.channels, input_gain=cfg.input_gain),
        objective=label_obj if labels else pose_obj,
        batch=batch,
        val_batch=val_batch,
        val_loss=pose_obj,
        export=export_fn,
        baseline=raw_pose,
        baseline_name="raw power (no mask)" if k == 0 else f"classical mask alone (k = {k})",
    )
    return fit(task, cfg, train_pairs, val_pairs, out, checkpoint, resume)
