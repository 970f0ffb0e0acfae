"""ONNX export of the mask and keypoint U-Nets with `onnx`'s helper API (DESIGN.md section 5).

Mask: input `scan` f32 [N, C, W, W], output `mask` f32 [N, C, W, W]. Keypoints: input `scan`
f32 [N, 1, W, W], outputs `locations`, `scores` [N, 1, W, W] and `descriptors` [N, D, W, W]
(`radar_slam.kind=keypoints`, plus `cell_px` and `descriptor_dim`). Ops Pad, Conv, Relu,
MaxPool, Resize (nearest, x2), Concat, Sigmoid, Slice; opset 17; metadata
`radar_slam.kind=mask`, `resolution_m`, `width_px`, `representation=cartesian`,
`trained_on`, plus `seed`, `training_steps`, `channels`, `val_loss` and `supervision`.
"""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from . import unet

OPSET = 17
IR_VERSION = 9


def _unet_nodes(params, in_channels: int, channels, width: int, stem: int = 1):
    """The U-Net's nodes and initialisers from input `scan` to the cropped pre-activation
    head output `z_crop` [N, C_out, W, W] (shared by the mask and keypoint models); `stem`
    as :func:`.unet.logits`."""
    levels = len(channels)
    p = unet.padded_size(width, levels, stem)
    nodes, inits = [], []

    def const(name, arr):
        inits.append(numpy_helper.from_array(np.asarray(arr), name))
        return name

    const("pads", np.array([0, 0, 0, 0, 0, 0, p - width, p - width], np.int64))
    nodes.append(helper.make_node("Pad", ["scan", "pads"], ["x_pad"], mode="constant"))

    def conv(x, name, relu=True):
        w = np.asarray(params[name]["w"], np.float32)
        b = np.asarray(params[name]["b"], np.float32)
        k = w.shape[-1]
        pad = k // 2
        out = f"{name}_z"
        nodes.append(
            helper.make_node(
                "Conv",
                [x, const(f"{name}.w", w), const(f"{name}.b", b)],
                [out],
                kernel_shape=[k, k],
                pads=[pad, pad, pad, pad],
            )
        )
        if relu:
            nodes.append(helper.make_node("Relu", [out], [f"{name}_r"]))
            return f"{name}_r"
        return out

    x = "x_pad"
    if stem > 1:
        nodes.append(helper.make_node("MaxPool", [x], ["x_stem"], kernel_shape=[stem, stem], strides=[stem, stem]))
        x = "x_stem"
    skips = []
    for lvl in range(levels):
        if lvl > 0:
            nodes.append(helper.make_node("MaxPool", [x], [f"pool{lvl}"], kernel_shape=[2, 2], strides=[2, 2]))
            x = f"pool{lvl}"
        x = conv(x, f"enc{lvl}a")
        x = conv(x, f"enc{lvl}b")
        skips.append(x)
    const("scales", np.array([1.0, 1.0, 2.0, 2.0], np.float32))
    for lvl in range(levels - 2, -1, -1):
        nodes.append(
            helper.make_node(
                "Resize",
                [x, "", "scales"],
                [f"up{lvl}"],
                mode="nearest",
                coordinate_transformation_mode="asymmetric",
                nearest_mode="floor",
            )
        )
        nodes.append(helper.make_node("Concat", [f"up{lvl}", skips[lvl]], [f"cat{lvl}"], axis=1))
        x = conv(f"cat{lvl}", f"dec{lvl}a")
        x = conv(x, f"dec{lvl}b")
    z = conv(x, "head", relu=False)
    if stem > 1:
        const("stem_scales", np.array([1.0, 1.0, float(stem), float(stem)], np.float32))
        nodes.append(
            helper.make_node(
                "Resize",
                [z, "", "stem_scales"],
                ["z_full"],
                mode="nearest",
                coordinate_transformation_mode="asymmetric",
                nearest_mode="floor",
            )
        )
        z = "z_full"
    const("starts", np.array([0, 0], np.int64))
    const("ends", np.array([width, width], np.int64))
    const("axes", np.array([2, 3], np.int64))
    nodes.append(helper.make_node("Slice", [z, "starts", "ends", "axes"], ["z_crop"]))
    return nodes, inits


def _model(nodes, inits, name, inputs, outputs, metadata: dict) -> onnx.ModelProto:
    graph = helper.make_graph(nodes, name, inputs, outputs, inits)
    model = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="radar_slam_train"
    )
    model.ir_version = IR_VERSION
    helper.set_model_props(model, {k: str(v) for k, v in metadata.items()})
    onnx.checker.check_model(model)
    return model


def mask_model(params, in_channels: int, channels, width: int, metadata: dict, stem: int = 1) -> onnx.ModelProto:
    nodes, inits = _unet_nodes(params, in_channels, channels, width, stem)
    nodes.append(helper.make_node("Sigmoid", ["z_crop"], ["mask"]))
    shape = ["N", in_channels, width, width]
    return _model(
        nodes,
        inits,
        "radar_slam_mask_unet",
        [helper.make_tensor_value_info("scan", TensorProto.FLOAT, shape)],
        [helper.make_tensor_value_info("mask", TensorProto.FLOAT, shape)],
        metadata,
    )


def keypoint_model(params, channels, width: int, descriptor_dim: int, metadata: dict) -> onnx.ModelProto:
    """The keypoint U-Net (Under the Radar): one head of 2 + D channels split into
    `locations` (channel 0, logits), `scores` (channel 1, logits) and `descriptors`
    (channels 2.., raw); the cell softmax, sigmoid, sampling and normalisation are the
    caller's (radar-keypoints `postprocess`; :mod:`.keypoints` in training)."""
    nodes, inits = _unet_nodes(params, 1, channels, width)
    for name, lo, hi in (("locations", 0, 1), ("scores", 1, 2), ("descriptors", 2, 2 + descriptor_dim)):
        s = f"{name}_starts"
        inits.append(numpy_helper.from_array(np.array([lo], np.int64), s))
        inits.append(numpy_helper.from_array(np.array([hi], np.int64), f"{name}_ends"))
        inits.append(numpy_helper.from_array(np.array([1], np.int64), f"{name}_axes"))
        nodes.append(helper.make_node("Slice", ["z_crop", s, f"{name}_ends", f"{name}_axes"], [name]))
    return _model(
        nodes,
        inits,
        "radar_slam_keypoint_unet",
        [helper.make_tensor_value_info("scan", TensorProto.FLOAT, ["N", 1, width, width])],
        [
            helper.make_tensor_value_info("locations", TensorProto.FLOAT, ["N", 1, width, width]),
            helper.make_tensor_value_info("scores", TensorProto.FLOAT, ["N", 1, width, width]),
            helper.make_tensor_value_info("descriptors", TensorProto.FLOAT, ["N", descriptor_dim, width, width]),
        ],
        metadata,
    )


def save(model: onnx.ModelProto, path: str) -> None:
    import os

    tmp = path + ".tmp"
    onnx.save(model, tmp)
    os.replace(tmp, path)


def run_onnx(path_or_model, scan: np.ndarray) -> np.ndarray:
    """The mask ONNX Runtime computes (1 thread)."""
    return run_onnx_outputs(path_or_model, scan, ["mask"])[0]


def run_onnx_outputs(path_or_model, scan: np.ndarray, names) -> list:
    """The named outputs ONNX Runtime computes (1 thread)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    src = path_or_model if isinstance(path_or_model, str) else path_or_model.SerializeToString()
    sess = ort.InferenceSession(src, opts, providers=["CPUExecutionProvider"])
    return sess.run(list(names), {"scan": scan.astype(np.float32)})
