"""Under the Radar training: the post-processing is radar-keypoints', the weighted SVD and the
rotation augmentation are exact, a few steps lower the pose loss, the ONNX export computes
what JAX computes, and a killed run resumes to an uninterrupted run's result. Tiny grids on
the real Oxford tiny pairs, so each test takes seconds (after XLA's compile)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import onnx
import optax
from scipy.ndimage import gaussian_filter

from radar_slam_train import export
from radar_slam_train import keypoints as K
from radar_slam_train.data import Dataset, PolarCache
from radar_slam_train.geometry import rotate

from conftest import kill_and_resume

SMALL = dict(resolution_m=1.0, width_px=64, cell_px=8, descriptor_dim=8, channels=(4, 8), batch=4, max_gap=2)


def test_postprocessing_is_radar_keypoints_and_kabsch_is_exact():
    rng = np.random.default_rng(0)
    w, cell, d = 36, 8, 5  # 36 is not a multiple of 8: smaller edge cells, as Rust allows
    loc = rng.normal(size=(w, w)).astype(np.float32) * 3
    sc = rng.normal(size=(w, w)).astype(np.float32)
    desc = rng.normal(size=(d, w, w)).astype(np.float32)
    pix, scores, descs, emb = K.postprocess_numpy(loc, sc, desc, cell)
    assert len(pix) == 25
    dense, _, u, v, s, dd = K.frame(jnp.asarray(loc), jnp.asarray(sc), jnp.asarray(desc), cell)
    assert np.abs(np.asarray(u) - pix[:, 0]).max() < 1e-4 and np.abs(np.asarray(v) - pix[:, 1]).max() < 1e-4
    assert np.abs(np.asarray(s) - scores).max() < 1e-5
    assert np.abs(np.asarray(dd) - descs).max() < 1e-4
    assert np.abs(np.asarray(K.embedding(dense)) - emb).max() < 1e-5
    # the weighted SVD recovers a known T_dst_src from weighted exact correspondences
    src = rng.normal(size=(50, 2)).astype(np.float32) * 20
    yaw, t = 0.3, np.array([1.5, -0.7], np.float32)
    r = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]], np.float32)
    dst = src @ r.T + t
    dst[:5] += 40  # outliers with zero weight
    wts = np.ones(50, np.float32)
    wts[:5] = 0
    pose = np.asarray(K.weighted_kabsch(jnp.asarray(src), jnp.asarray(dst), jnp.asarray(wts)))
    assert np.abs(pose - [1.5, -0.7, 0.3]).max() < 1e-4
    assert float(K.pose_error(jnp.asarray(pose), jnp.array([1.5, -0.7, 0.3]), 10.0)) < 1e-3


def test_rotation_augmentation_rotates_the_scan_about_the_sensor(tiny):
    d = Dataset(tiny)
    cache = PolarCache([d], 1.0, 101)
    step = cache.row_step(0, 0)
    assert abs(step - 2 * math.pi / 400) < 1e-3
    roll = 37
    rolled = cache.image(0, 0, roll)
    disk = np.hypot(*np.meshgrid(np.arange(101) - 50, np.arange(101) - 50)) < 45

    def corr(theta):  # of the smoothed images (speckle does not survive two interpolations)
        rotated = np.asarray(rotate(jnp.asarray(cache.image(0, 0)), theta))
        a, b = gaussian_filter(rolled, 1.5)[disk], gaussian_filter(rotated, 1.5)[disk]
        return np.corrcoef(a, b)[0, 1]

    assert corr(roll * step) > 0.95  # measured 0.988
    assert corr(-roll * step) < 0.3 and corr(0.0) < 0.3  # measured 0.02
    # the batch's gt follows: content at p appears at R(roll step) p, so T_{e,l'} = T_{e,l} R(-roll step)
    cfg = K.KeypointTrainConfig(data=[tiny], **SMALL, rotate_deg=180)
    pair = d.pairs(1)[0]
    _, _, poses, *_ = K.make_batch(PolarCache([d], 1.0, 64), [pair], cfg, [3, 0], rotate=True)
    rng = np.random.default_rng([3, 0])
    m = int(round(math.pi / step))
    k = int(rng.integers(-m, m + 1))
    want = math.atan2(math.sin(pair.pose[2] - k * step), math.cos(pair.pose[2] - k * step))
    assert abs(poses[0, 2] - want) < 1e-6 and abs(poses[0, 0] - pair.pose[0]) < 1e-6


def test_pose_supervision_lowers_the_keypoint_loss(tiny):
    cfg = K.KeypointTrainConfig(data=[tiny], **SMALL, lr=3e-3)
    d = Dataset(tiny)
    batch = K.make_batch(PolarCache([d], cfg.resolution_m, cfg.width_px), d.pairs(2)[:4], cfg, [0, 0], rotate=True)
    objective, prior_loss = K.make_loss(cfg)
    params = K.init_params(cfg)
    opt = optax.adam(cfg.lr)
    state = opt.init(params)
    grad = jax.jit(jax.value_and_grad(objective))
    losses = []
    for _ in range(12):
        loss, g = grad(params, *batch)
        losses.append(float(loss))
        upd, state = opt.update(g, state, params)
        params = optax.apply_updates(params, upd)
    assert all(np.isfinite(losses)) and losses[0] > 0
    assert losses[-1] < 0.9 * losses[0], losses
    assert float(prior_loss(*batch)) > 0


def test_keypoint_export_matches_jax():
    cfg = K.KeypointTrainConfig(**SMALL)
    params = K.init_params(cfg)
    key = jax.random.PRNGKey(4)
    for name in params:
        key, sub = jax.random.split(key)
        params[name]["b"] = params[name]["b"] + 0.1 * jax.random.normal(sub, params[name]["b"].shape)
    params["head"]["w"] = params["head"]["w"] * 30.0
    x = np.random.default_rng(5).random((2, 1, 64, 64), dtype=np.float32)
    meta = K.metadata(cfg, "test")
    model = export.keypoint_model(jax.device_get(params), cfg.channels, 64, cfg.descriptor_dim, meta)
    ours = [np.asarray(a) for a in K.heads(params, x, len(cfg.channels))]
    theirs = export.run_onnx_outputs(model, x, ["locations", "scores", "descriptors"])
    assert theirs[0].shape == (2, 1, 64, 64) and theirs[1].shape == (2, 1, 64, 64)
    assert theirs[2].shape == (2, cfg.descriptor_dim, 64, 64)
    for a, b in zip([ours[0][:, None], ours[1][:, None], ours[2]], theirs):
        assert np.abs(a - b).max() <= 1e-5
        assert a.std() > 0.02
    props = {p.key: p.value for p in model.metadata_props}
    assert props["radar_slam.kind"] == "keypoints" and props["cell_px"] == "8" and props["descriptor_dim"] == "8"
    assert props["representation"] == "cartesian" and props["width_px"] == "64"
    assert model.opset_import[0].version >= 17


def test_score_ablation_weighs_every_keypoint_alike_in_training_and_export(tiny):
    cfg = K.KeypointTrainConfig(data=[tiny], **SMALL, scores=False)
    d = Dataset(tiny)
    batch = K.make_batch(PolarCache([d], cfg.resolution_m, cfg.width_px), d.pairs(2)[:4], cfg, [0, 0], rotate=True)
    objective, _ = K.make_loss(cfg)
    params = K.init_params(cfg)
    loss, g = jax.value_and_grad(objective)(params, *batch)
    # the score channel gets no gradient, the locations and descriptors do
    assert np.isfinite(float(loss))
    assert float(jnp.abs(g["head"]["w"][1]).max()) == 0.0 and float(jnp.abs(g["head"]["b"][1])) == 0.0
    assert float(jnp.abs(g["head"]["w"][0]).max()) > 0 and float(jnp.abs(g["head"]["w"][2:]).max()) > 0
    # with learned scores the same batch's loss differs (the scores weigh the SVD)
    learned, _ = K.make_loss(K.KeypointTrainConfig(data=[tiny], **SMALL))
    assert abs(float(learned(params, *batch)) - float(loss)) > 1e-6
    # the export carries the constant score, so the Rust front end weighs keypoints alike too
    x = np.random.default_rng(5).random((1, 1, 64, 64), dtype=np.float32)
    model = export.keypoint_model(jax.device_get(K.without_scores(jax.device_get(params))), cfg.channels, 64, cfg.descriptor_dim, K.metadata(cfg, "test"))
    loc, sc, desc = export.run_onnx_outputs(model, x, ["locations", "scores", "descriptors"])
    assert np.abs(sc - K.ABLATED_SCORE_LOGIT).max() <= 1e-5
    ours = K.heads(params, x, len(cfg.channels))
    assert np.abs(loc[:, 0] - np.asarray(ours[0])).max() <= 1e-5 and np.abs(desc - np.asarray(ours[2])).max() <= 1e-5
    assert {p.key: p.value for p in model.metadata_props}["scores"] == "ablated"


def test_place_loss_is_infonce_of_the_embeddings_and_adds_to_the_pose_loss(tiny):
    d = Dataset(tiny)
    cfg = K.KeypointTrainConfig(data=[tiny], **SMALL, place_weight=0.5)
    batch = K.make_batch(PolarCache([d], cfg.resolution_m, cfg.width_px), d.pairs(2)[:4], cfg, [0, 0], rotate=True)
    params = K.init_params(cfg)
    with_place, _ = K.make_loss(cfg)
    pose_only, _ = K.make_loss(K.KeypointTrainConfig(data=[tiny], **SMALL))
    # the same term computed from the ONNX-side post-processing (numpy)
    model = export.keypoint_model(jax.device_get(params), cfg.channels, 64, cfg.descriptor_dim, K.metadata(cfg, "test"))
    embs = []
    for images in (batch[0], batch[1]):
        out = export.run_onnx_outputs(model, images[:, None].astype(np.float32), ["locations", "scores", "descriptors"])
        embs.append(np.stack([K.postprocess_numpy(out[0][i, 0], out[1][i, 0], out[2][i], cfg.cell_px)[3] for i in range(4)]))
    logits = embs[0] @ embs[1].T / cfg.place_temperature
    lse = lambda z, ax: np.log(np.exp(z - z.max(ax, keepdims=True)).sum(ax)) + z.max(ax)  # noqa: E731
    want = 0.5 * (np.mean(lse(logits, 1) - np.diag(logits)) + np.mean(lse(logits, 0) - np.diag(logits)))
    got = float(with_place(params, *batch)) - float(pose_only(params, *batch))
    assert abs(got - 0.5 * want) < 1e-3 * max(1.0, want), (got, want)
    assert 0 < want < 2 * math.log(4) + 1


def test_keypoints_cli_trains_checkpoints_and_resumes_after_a_kill(tiny, tmp_path):
    args = ["--data", tiny, "--resolution", "2.0", "--width", "32", "--channels", "4,8", "--cell", "8",
            "--descriptor-dim", "4", "--steps", "5", "--checkpoint-every", "1", "--val-every", "5", "--seed", "12"]
    ref, out = kill_and_resume("keypoints", args, tmp_path, steps=5)
    x = np.random.default_rng(0).random((1, 1, 32, 32), dtype=np.float32)
    names = ["locations", "scores", "descriptors"]
    for a, b in zip(export.run_onnx_outputs(str(ref), x, names), export.run_onnx_outputs(str(out), x, names)):
        assert np.abs(a - b).max() <= 1e-6
    meta = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    assert meta["radar_slam.kind"] == "keypoints" and meta["seed"] == "12"
    assert meta["cell_px"] == "8" and meta["descriptor_dim"] == "4" and float(meta["resolution_m"]) == 2.0
    assert "tiny" in meta["trained_on"] and float(meta["val_loss"]) > 0
