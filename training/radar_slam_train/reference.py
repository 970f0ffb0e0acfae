"""A small reference output of a shipped model on real scans, for the Rust load test
(tests/tests/nn_trained_models.rs): the input is the SDK Cartesian image of each scan on the
model's grid (what radar-io's CartesianGrid computes to 1e-5). For a mask model, the mask
ONNX Runtime gives, sampled every `stride` pixels; for a keypoint model, every cell's
keypoint (row, column, score, in radar-keypoints' row-major cell order, all cells) and the
max-pooled place embedding, post-processed from ONNX Runtime's outputs as radar-keypoints
does it (:func:`.keypoints.postprocess_numpy`)."""

from __future__ import annotations

import json
import os

import numpy as np
import onnx

from .data import cartesian_sdk, read_polar_png
from .export import run_onnx


def model_input(model_path: str, scans: list[str]) -> np.ndarray:
    meta = {p.key: p.value for p in onnx.load(model_path).metadata_props}
    res, width = float(meta["resolution_m"]), int(meta["width_px"])
    chans = [cartesian_sdk(read_polar_png(s), res, width) for s in scans]
    return np.stack(chans)[None].astype(np.float32)


def make_keypoint_reference(model_path: str, scans: list[str]) -> dict:
    from .export import run_onnx_outputs
    from .keypoints import postprocess_numpy

    meta = {p.key: p.value for p in onnx.load(model_path).metadata_props}
    x = model_input(model_path, scans)
    loc, sc, desc = run_onnx_outputs(model_path, x, ["locations", "scores", "descriptors"])
    pix, scores, _, emb = postprocess_numpy(loc[0, 0], sc[0, 0], desc[0], int(meta["cell_px"]))
    return {
        "model": os.path.basename(model_path),
        "kind": "keypoints",
        "scans": [os.path.basename(s) for s in scans],
        "input": "radar-io CartesianGrid (SDK conventions, crossover) of the scan on the model's grid",
        "keypoints": [[round(float(u), 6), round(float(v), 6), round(float(s), 7)] for (u, v), s in zip(pix, scores)],
        "embedding": [round(float(e), 7) for e in emb],
    }


def make_reference(model_path: str, scans: list[str], stride: int = 10) -> dict:
    kind = {p.key: p.value for p in onnx.load(model_path).metadata_props}.get("radar_slam.kind")
    if kind == "keypoints":
        return make_keypoint_reference(model_path, scans)
    x = model_input(model_path, scans)
    mask = run_onnx(model_path, x)
    return {
        "model": os.path.basename(model_path),
        "scans": [os.path.basename(s) for s in scans],
        "input": "radar-io CartesianGrid (SDK conventions, crossover) of each scan on the model's grid",
        "stride": stride,
        "samples": mask[0, :, ::stride, ::stride].round(7).tolist(),
        "mean": [float(m) for m in mask[0].mean(axis=(1, 2))],
    }


def write_reference(model_path: str, scans: list[str], out: str, stride: int = 10) -> dict:
    ref = make_reference(model_path, scans, stride)
    with open(out, "w") as f:
        json.dump(ref, f, indent=None, separators=(",", ":"))
        f.write("\n")
    return ref
