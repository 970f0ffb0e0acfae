"""Training lowers the loss, the ONNX export computes what JAX computes, and a killed run
resumes to exactly the result of an uninterrupted one. Tiny grid (1.6 m/px, 63 px) on the
real Oxford tiny pairs, so each test takes seconds."""

import dataclasses
import os

import jax
import numpy as np
import onnx
import optax
import pytest

from radar_slam_train import export, unet
from radar_slam_train.data import Dataset, ScanCache
from radar_slam_train.train import MaskTrainConfig, _unflatten, make_loss, priors_for, train_mask

from conftest import kill_and_resume

SMALL = dict(resolution_m=1.6, width_px=63, channels=(4, 8), batch=4, half_shift_px=6, max_gap=2)


def cfg_for(data, **kw):
    return MaskTrainConfig(data=[data], **{**SMALL, **kw})


@pytest.mark.parametrize("dual,gates", [(False, "raw"), (True, "raw"), (False, "classical")])
def test_pose_supervision_lowers_the_loss(tiny, dual, gates):
    cfg = cfg_for(tiny, dual=dual, lr=1e-2, gates=gates)
    d = Dataset(tiny)
    pairs = d.pairs(2)[:4]
    k = cfg.k_strongest if gates == "classical" else 0
    e, l_, poses = ScanCache([d], cfg.resolution_m, cfg.width_px, k_strongest=k).batch(pairs)
    priors = priors_for(poses, cfg, [0, 0])
    objective, _ = make_loss(cfg)
    params = unet.init_params(jax.random.PRNGKey(0), 2 if dual else 1, cfg.channels)
    opt = optax.adam(cfg.lr)
    state = opt.init(params)
    grad = jax.jit(jax.value_and_grad(objective))
    first = None
    for _ in range(12):
        loss, g = grad(params, e, l_, poses, priors)
        first = float(loss) if first is None else first
        upd, state = opt.update(g, state, params)
        params = optax.apply_updates(params, upd)
    last = float(objective(params, e, l_, poses, priors))
    assert np.isfinite(first) and first > 0
    assert last < 0.8 * first, (first, last)


def test_label_supervision_lowers_the_loss(sim_labels):
    cfg = cfg_for(sim_labels, supervision="labels", lr=1e-2)
    d = Dataset(sim_labels)
    assert d.has_labels
    pairs = d.pairs(1)[:4]
    e, l_, _, le, ll = ScanCache([d], cfg.resolution_m, cfg.width_px).batch(pairs, labels=True)
    assert 0 < le.mean() < 1  # some static structure, not all
    _, objective = make_loss(cfg)
    params = unet.init_params(jax.random.PRNGKey(1), 1, cfg.channels)
    opt = optax.adam(cfg.lr)
    state = opt.init(params)
    grad = jax.jit(jax.value_and_grad(objective))
    losses = []
    for _ in range(15):
        loss, g = grad(params, e, l_, le, ll)
        losses.append(float(loss))
        upd, state = opt.update(g, state, params)
        params = optax.apply_updates(params, upd)
    assert losses[-1] < 0.7 * losses[0], losses


@pytest.mark.parametrize("c_in,channels,width,stem", [(1, (4, 8, 16), 63, 1), (2, (4, 8), 251, 1), (1, (4, 8, 16), 251, 2)])
def test_export_matches_jax(c_in, channels, width, stem):
    params = unet.init_params(jax.random.PRNGKey(3), c_in, channels, head_bias=0.0)
    # make the weights non-trivial: a few random perturbations of every layer
    key = jax.random.PRNGKey(4)
    for name in params:
        key, sub = jax.random.split(key)
        params[name]["b"] = params[name]["b"] + 0.1 * jax.random.normal(sub, params[name]["b"].shape)
    params["head"]["w"] = params["head"]["w"] * (30.0 if stem == 1 else 200.0)
    x = np.random.default_rng(5).random((2, c_in, width, width), dtype=np.float32)
    meta = {"radar_slam.kind": "mask", "resolution_m": "0.4", "width_px": str(width), "representation": "cartesian", "trained_on": "test", "seed": "3"}
    model = export.mask_model(params, c_in, channels, width, meta, stem)
    ours = np.asarray(unet.mask(params, x, len(channels), stem))
    theirs = export.run_onnx(model, x)
    assert theirs.shape == ours.shape == x.shape
    assert np.abs(ours - theirs).max() <= 1e-5
    assert 0.02 < ours.std()  # a mask that varies, so the comparison means something
    assert model.opset_import[0].version >= 17


def _onnx_out(path, x):
    return export.run_onnx(path, x)


def test_cli_trains_checkpoints_and_resumes_after_a_kill(tiny, tmp_path):
    args = ["--data", tiny, "--resolution", "1.6", "--width", "63", "--channels", "4,8", "--max-gap", "2",
            "--steps", "6", "--checkpoint-every", "1", "--val-every", "3", "--seed", "11"]
    ref, out = kill_and_resume("mask", args, tmp_path, steps=6)
    x = np.random.default_rng(0).random((1, 1, 63, 63), dtype=np.float32)
    assert np.abs(_onnx_out(str(ref), x) - _onnx_out(str(out), x)).max() <= 1e-6
    meta = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    assert meta["radar_slam.kind"] == "mask" and meta["seed"] == "11"
    assert meta["width_px"] == "63" and float(meta["resolution_m"]) == 1.6
    assert meta["representation"] == "cartesian" and "tiny" in meta["trained_on"]
    assert float(meta["val_loss"]) > 0


def test_keep_best_exports_the_lowest_validation_loss_and_a_cosine_schedule_damps_the_end(tmp_path, monkeypatch):
    """Adam at a large step on (w - 1)^2 overshoots and oscillates: the last parameters are
    not the best validated ones. With keep_best the export is the best, also when the run is
    resumed from a checkpoint partway (the best so far travels in the checkpoint)."""
    from radar_slam_train import train as T

    exported = []
    def save(model, path):
        exported.append(model)
        open(path, "wb").close()

    monkeypatch.setattr(T.export, "save", save)
    loss = lambda p, target: (p["layer"]["w"] - target[0]) ** 2  # noqa: E731
    task = lambda: T.Task(  # noqa: E731
        describe="a scalar",
        params={"layer": {"w": jax.numpy.zeros(())}},
        objective=loss,
        batch=lambda pairs, step: (np.ones(1, np.float32),),
        val_batch=lambda chunk, i: (np.ones(1, np.float32),),
        val_loss=loss,
        export=lambda params, history, final: (float(params["layer"]["w"]), final, history),
        baseline=None,
    )
    cfg = MaskTrainConfig(steps=12, lr=0.7, clip_grad_norm=0.0, val_every=1, checkpoint_every=1, keep_best=True, batch=1)
    T.fit(task(), cfg, [0, 1], [0], str(tmp_path / "a.onnx"))
    w, final, history = exported[-1]
    vals = [v for _, v in history["val"]]
    assert final == min(vals) and vals[-1] > 1.5 * min(vals), vals
    assert abs((w - 1.0) ** 2 - final) < 1e-6
    # the same run in two parts: 5 steps, then resumed to 12
    T.fit(task(), dataclasses.replace(cfg, steps=5), [0, 1], [0], str(tmp_path / "b.onnx"))
    T.fit(task(), cfg, [0, 1], [0], str(tmp_path / "b.onnx"))
    assert exported[-1][:2] == (w, final)
    # without keep_best the last parameters are exported
    T.fit(task(), dataclasses.replace(cfg, keep_best=False), [0, 1], [0], str(tmp_path / "c.onnx"))
    assert exported[-1][1] == vals[-1]
    # a cosine schedule damps the oscillation: the last parameters end nearer the minimum
    T.fit(task(), dataclasses.replace(cfg, keep_best=False, lr_schedule="cosine"), [0, 1], [0], str(tmp_path / "d.onnx"))
    assert exported[-1][1] < 0.1 * vals[-1], (exported[-1][1], vals[-1])
