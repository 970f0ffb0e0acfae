"""The models shipped in models/ are what the training code computes: rebuilt from the ONNX
file's weights, the JAX U-Net reproduces the committed reference (which the Rust test
tests/tests/nn_trained_models.rs checks radar-nn against) on a real scan."""

import glob
import json
import os

import numpy as np
import onnx
from onnx import numpy_helper

from radar_slam_train import unet
from radar_slam_train.export import run_onnx
from radar_slam_train.reference import model_input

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
        assert meta["radar_slam.kind"] == "mask" and meta["representation"] == "cartesian"
        assert "seed" in meta and meta["trained_on"]
        channels = tuple(int(c) for c in meta["channels"].split(","))
        x = model_input(path, [os.path.join(tiny, "radar", s) for s in ref["scans"]])
        s = ref["stride"]
        want = np.array(ref["samples"], np.float32)
        ours = np.asarray(unet.mask(params_from_onnx(model), x, len(channels)))[0, :, ::s, ::s]
        ort = run_onnx(path, x)[0, :, ::s, ::s]
        assert np.abs(ours - want).max() <= 1e-5, ref_path
        assert np.abs(ort - want).max() <= 1e-6, ref_path
        assert want.max() - want.min() > 0.2  # the mask keeps some returns and drops others
