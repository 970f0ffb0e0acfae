#!/usr/bin/env python3
"""Builds tiny ONNX models with known outputs for the radar-nn tests (DESIGN.md section 5).

Usage: .venv/bin/python scripts/make_test_models.py OUT_DIR [--width 16] [--resolution 0.4]
       [--descriptor-dim 8] [--cell-px 4]

Every model follows the contract unless its name says otherwise. Valid models and their
exact outputs (x is the input `scan`, sigmoid(z) = 1 / (1 + exp(-z))):

  mask_single.onnx       scan [N,1,W,W] -> mask = sigmoid(4 x - 2)
  mask_dual.onnx         scan [N,2,W,W] -> mask[:,0] = sigmoid(3 x0 - 1 x1 + 0.5)
                                           mask[:,1] = sigmoid(-2 x0 + 5 x1 - 1)
  mask_dynamic.onnx      scan [N,1,H,W] (H, W symbolic) -> mask = sigmoid(4 x - 2)
  mask_polar.onnx        representation=polar, scan [N,1,8,W] -> mask = sigmoid(4 x - 2)
  mask_gate.onnx         as mask_single, with gates=classical, k_strongest=5: the odometry
                         feeds it the power and multiplies the 5-strongest image by its mask
  keypoints.onnx         scan [N,1,W,W] -> locations = 2 x, scores = x - 0.5,
                                           descriptors[:,d] = (d + 1) x - 0.1 d  (d < D)

Deliberately wrong models (each breaks exactly one rule):

  wrong_kind.onnx             a valid mask graph whose metadata says kind=keypoints
  wrong_width.onnx            metadata width_px = W + 1, input is W x W
  wrong_output_name.onnx      mask graph whose output is called `out`
  wrong_channels.onnx         mask graph with C = 3
  missing_kind.onnx           mask graph without `radar_slam.kind`
  bad_resolution.onnx         resolution_m = "fine" (not a number)
  wrong_descriptor_dim.onnx   keypoint graph with descriptor_dim = D + 1 in the metadata
  missing_descriptors.onnx    keypoint graph without the `descriptors` output
  keypoints_no_cell.onnx      keypoint graph without `cell_px` in the metadata
  not_a_model.onnx            random bytes

A manifest (models.json) lists every file with its width, resolution and formula constants.
"""

import argparse
import json
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17
IR_VERSION = 9
TRAINED_ON = "nothing: a hand-made test model from scripts/make_test_models.py"


def metadata(kind, width, resolution, representation="cartesian", **extra):
    props = {
        "radar_slam.kind": kind,
        "resolution_m": repr(float(resolution)),
        "width_px": str(width),
        "representation": representation,
        "trained_on": TRAINED_ON,
    }
    props.update({k: str(v) for k, v in extra.items()})
    return {k: v for k, v in props.items() if v is not None and v != "None"}


def save(path, nodes, inputs, outputs, initializers, props):
    graph = helper.make_graph(nodes, os.path.basename(path), inputs, outputs, initializers)
    model = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", OPSET)],
        producer_name="radar-slam make_test_models.py",
    )
    model.ir_version = IR_VERSION
    helper.set_model_props(model, props)
    onnx.checker.check_model(model)
    onnx.save(model, path)


def tensor(name, shape):
    return helper.make_tensor_value_info(name, TensorProto.FLOAT, shape)


def conv_sigmoid(out_dir, name, weights, bias, shape, props, output="mask"):
    """A 1x1 convolution with `weights` [C_out, C_in] and `bias` [C_out], then a sigmoid."""
    weights = np.asarray(weights, dtype=np.float32)
    c_out, c_in = weights.shape
    w = numpy_helper.from_array(weights.reshape(c_out, c_in, 1, 1), "w")
    b = numpy_helper.from_array(np.asarray(bias, dtype=np.float32), "b")
    nodes = [
        helper.make_node("Conv", ["scan", "w", "b"], ["z"], kernel_shape=[1, 1]),
        helper.make_node("Sigmoid", ["z"], [output]),
    ]
    out_shape = [shape[0], c_out] + list(shape[2:])
    save(
        os.path.join(out_dir, name),
        nodes,
        [tensor("scan", shape)],
        [tensor(output, out_shape)],
        [w, b],
        props,
    )


def keypoint_model(out_dir, name, width, descriptor_dim, props, with_descriptors=True):
    """locations = 2 x, scores = x - 0.5, descriptors[d] = (d + 1) x - 0.1 d."""
    two = numpy_helper.from_array(np.array(2.0, dtype=np.float32), "two")
    half = numpy_helper.from_array(np.array(0.5, dtype=np.float32), "half")
    d = np.arange(descriptor_dim, dtype=np.float32)
    w = numpy_helper.from_array((d + 1.0).reshape(descriptor_dim, 1, 1, 1), "w")
    b = numpy_helper.from_array((-0.1 * d).astype(np.float32), "b")
    shape = ["N", 1, width, width]
    nodes = [
        helper.make_node("Mul", ["scan", "two"], ["locations"]),
        helper.make_node("Sub", ["scan", "half"], ["scores"]),
    ]
    outputs = [tensor("locations", shape), tensor("scores", shape)]
    inits = [two, half]
    if with_descriptors:
        nodes.append(helper.make_node("Conv", ["scan", "w", "b"], ["descriptors"], kernel_shape=[1, 1]))
        outputs.append(tensor("descriptors", ["N", descriptor_dim, width, width]))
        inits += [w, b]
    save(os.path.join(out_dir, name), nodes, [tensor("scan", shape)], outputs, inits, props)


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir")
    parser.add_argument("--width", type=int, default=16, help="Cartesian grid width W (pixels)")
    parser.add_argument("--resolution", type=float, default=0.4, help="grid resolution (m/px)")
    parser.add_argument("--descriptor-dim", type=int, default=8, help="keypoint descriptor length D")
    parser.add_argument("--cell-px", type=int, default=4, help="keypoint cell size (pixels)")
    args = parser.parse_args(argv)
    out, w, res, dd = args.out_dir, args.width, args.resolution, args.descriptor_dim
    os.makedirs(out, exist_ok=True)

    single = ([[4.0]], [-2.0])
    dual = ([[3.0, -1.0], [-2.0, 5.0]], [0.5, -1.0])
    mask_meta = metadata("mask", w, res)
    kp_meta = metadata("keypoints", w, res, cell_px=args.cell_px, descriptor_dim=dd)

    conv_sigmoid(out, "mask_single.onnx", *single, ["N", 1, w, w], mask_meta)
    conv_sigmoid(out, "mask_dual.onnx", *dual, ["N", 2, w, w], mask_meta)
    conv_sigmoid(out, "mask_dynamic.onnx", *single, ["N", 1, "H", "W"], mask_meta)
    conv_sigmoid(out, "mask_polar.onnx", *single, ["N", 1, 8, w], metadata("mask", w, res, "polar"))
    conv_sigmoid(out, "mask_gate.onnx", *single, ["N", 1, w, w], {**mask_meta, "gates": "classical", "k_strongest": "5"})
    keypoint_model(out, "keypoints.onnx", w, dd, kp_meta)

    conv_sigmoid(out, "wrong_kind.onnx", *single, ["N", 1, w, w], metadata("keypoints", w, res))
    conv_sigmoid(out, "wrong_width.onnx", *single, ["N", 1, w, w], metadata("mask", w + 1, res))
    conv_sigmoid(out, "wrong_output_name.onnx", *single, ["N", 1, w, w], mask_meta, output="out")
    conv_sigmoid(out, "wrong_channels.onnx", np.eye(3), np.zeros(3), ["N", 3, w, w], mask_meta)
    no_kind = {k: v for k, v in mask_meta.items() if k != "radar_slam.kind"}
    conv_sigmoid(out, "missing_kind.onnx", *single, ["N", 1, w, w], no_kind)
    conv_sigmoid(out, "bad_resolution.onnx", *single, ["N", 1, w, w], {**mask_meta, "resolution_m": "fine"})
    keypoint_model(
        out,
        "wrong_descriptor_dim.onnx",
        w,
        dd,
        metadata("keypoints", w, res, cell_px=args.cell_px, descriptor_dim=dd + 1),
    )
    keypoint_model(out, "missing_descriptors.onnx", w, dd, kp_meta, with_descriptors=False)
    no_cell = {k: v for k, v in kp_meta.items() if k != "cell_px"}
    keypoint_model(out, "keypoints_no_cell.onnx", w, dd, no_cell)
    with open(os.path.join(out, "not_a_model.onnx"), "wb") as f:
        f.write(np.random.default_rng(7).integers(0, 256, 256, dtype=np.uint8).tobytes())

    manifest = {
        "width_px": w,
        "resolution_m": res,
        "descriptor_dim": dd,
        "cell_px": args.cell_px,
        "mask_single": {"weights": single[0], "bias": single[1]},
        "mask_dual": {"weights": dual[0], "bias": dual[1]},
        "files": sorted(f for f in os.listdir(out) if f.endswith(".onnx")),
    }
    with open(os.path.join(out, "models.json"), "w") as f:
        json.dump(manifest, f, indent=2)
    print(f"wrote {len(manifest['files'])} models to {out}")


if __name__ == "__main__":
    main(sys.argv[1:])
