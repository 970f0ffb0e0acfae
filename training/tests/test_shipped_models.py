"""The models shipped in models/ are what the training code computes: rebuilt from the ONNX
file's weights, the JAX U-Net (and for keypoint models the training code's post-processing)
reproduces the committed reference (which the Rust test tests/tests/nn_trained_models.rs
checks radar-nn and the Rust keypoint front end against) on a real scan."""

import glob
import json
import os

import numpy as np
import onnx
from onnx import numpy_helper

from radar_slam_train import keypoints as K
from radar_slam_train import unet
from radar_slam_train.export import run_onnx
from radar_slam_train.reference import make_keypoint_reference, model_input

MODELS = os.path.join(os.path.dirname(__file__), "..", "..", "models")


def params_from_onnx(model):
    params = {}
    for init in model.graph.initializer:
        if init.name.endswith(".w") or init.name.endswith(".b"):
            layer, kind = init.name.rsplit(".", 1)
            params.setdefault(layer, {})[kind] = numpy_helper.to_array(init)
    return params


def test_shipped_models_match_their_reference(tiny):
    refs = sorted(glob.glob(os.path.join(MODELS, "*.reference.json")))
    assert refs, "models/ ships mask models with references"
    for ref_path in refs:
        with open(ref_path) as f:
            ref = json.load(f)
        path = os.path.join(MODELS, ref["model"])
        model = onnx.load(path)
        meta = {p.key: p.value for p in model.metadata_props}
        if ref.get("kind") == "keypoints":
            check_keypoint_model(tiny, path, model, meta, ref)
            continue
        assert meta["radar_slam.kind"] == "mask" and meta["representation"] == "cartesian"
        assert "seed" in meta and meta["trained_on"]
        channels = tuple(int(c) for c in meta["channels"].split(","))
        x = model_input(path, [os.path.join(tiny, "radar", s) for s in ref["scans"]])
        s = ref["stride"]
        want = np.array(ref["samples"], np.float32)
        ours = np.asarray(unet.mask(params_from_onnx(model), x, len(channels), int(meta.get("stem", "1"))))[0, :, ::s, ::s]
        ort = run_onnx(path, x)[0, :, ::s, ::s]
        # JAX and ONNX Runtime on the same input, on this machine: the 1e-5
        assert np.abs(ours - ort).max() <= 1e-5, ref_path
        # ... and both against the reference written on the training machine: float32
        # convolutions follow each CPU's vector instructions (both runtimes differed from it
        # by 1.2e-5 on a fresh CI machine with the reference's own jax and onnxruntime)
        assert np.abs(ours - want).max() <= 3e-5, ref_path
        assert np.abs(ort - want).max() <= 3e-5, ref_path
        assert want.max() - want.min() > 0.2  # the mask keeps some returns and drops others


def check_keypoint_model(tiny, path, model, meta, ref):
    assert meta["radar_slam.kind"] == "keypoints" and meta["representation"] == "cartesian"
    assert "seed" in meta and meta["trained_on"]
    channels = tuple(int(c) for c in meta["channels"].split(","))
    scans = [os.path.join(tiny, "radar", s) for s in ref["scans"]]
    want = np.array(ref["keypoints"])
    # ONNX Runtime + the numpy post-processing: the reference itself, up to float32 rounding
    # (pixel positions reach 128, where one float32 step is 7.6e-6; other ONNX Runtime
    # releases order the sums differently)
    again = make_keypoint_reference(path, scans)
    np.testing.assert_allclose(np.array(again["keypoints"]), want, rtol=1e-6, atol=1e-5)
    # the JAX network and post-processing of training
    x = model_input(path, scans)
    loc, sc, desc = K.heads(params_from_onnx(model), x, len(channels))
    dense, _, u, v, s, _ = K.frame(loc[0], sc[0], desc[0], int(meta["cell_px"]))
    assert np.abs(np.asarray(u) - want[:, 0]).max() <= 1e-3
    assert np.abs(np.asarray(v) - want[:, 1]).max() <= 1e-3
    assert np.abs(np.asarray(s) - want[:, 2]).max() <= 1e-4
    assert np.abs(np.asarray(K.embedding(dense)) - np.array(ref["embedding"])).max() <= 1e-4
