"""The mask U-Net in plain JAX (no framework state: parameters are a dict of arrays).

Layout NCHW, weights OIHW, exactly the ops the ONNX export writes (:mod:`.export`):
input zero-padded on the bottom/right to a multiple of 2^(levels-1), per level two 3x3
convolutions + ReLU, 2x2 max-pooling down, nearest 2x upsampling up, skip concatenation,
a 1x1 head and a sigmoid, then cropped back to the input size. With `stem = s > 1` the input
is first max-pooled s x s and the head's output repeated s x s (nearest) before the crop: the
network runs at 1/s of the resolution (about 1/s^2 of the cost) and still maps W x W to W x W.

`channels=(8, 16, 32)` is the small CPU variant; the thesis' network is
`(8, 16, 32, 64, 128, 256)`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def conv_specs(in_channels: int, channels, out_channels: int):
    """[(name, c_in, c_out, k)] of every convolution of the U-Net."""
    specs = []
    c_prev = in_channels
    for lvl, c in enumerate(channels):
        specs.append((f"enc{lvl}a", c_prev, c, 3))
        specs.append((f"enc{lvl}b", c, c, 3))
        c_prev = c
    for lvl in range(len(channels) - 2, -1, -1):
        c = channels[lvl]
        specs.append((f"dec{lvl}a", c_prev + c, c, 3))
        specs.append((f"dec{lvl}b", c, c, 3))
        c_prev = c
    specs.append(("head", c_prev, out_channels, 1))
    return specs


def init_params(key, in_channels: int, channels, out_channels: int | None = None, head_bias: float = 0.0, input_gain: float = 1.0):
    """He-initialised weights; the head bias starts at `head_bias` so the initial mask is
    0.5 everywhere: the normalised correlation is scale-free, so training starts from the raw power's pose.
    `input_gain` scales the first convolution's weights: power / 255 is small (mean ~0.03), so
    with gain 1 the last decoder's activations are ~0.005 and the mask's logits move ~1e-4 a
    step: a run can sit at a constant mask for hundreds of steps (gain 20 gives unit-scale
    activations)."""
    out_channels = in_channels if out_channels is None else out_channels
    params = {}
    for name, ci, co, k in conv_specs(in_channels, channels, out_channels):
        key, sub = jax.random.split(key)
        std = np.sqrt(2.0 / (ci * k * k))
        w = jax.random.normal(sub, (co, ci, k, k), jnp.float32) * std
        b = jnp.zeros((co,), jnp.float32)
        if name == "head":
            w = w * 0.1
            b = b + head_bias
        if name == "enc0a":
            w = w * input_gain
        params[name] = {"w": w, "b": b}
    return params


def _conv(x, p, relu=True):
    k = p["w"].shape[-1]
    pad = k // 2
    y = jax.lax.conv_general_dilated(
        x, p["w"], (1, 1), [(pad, pad), (pad, pad)], dimension_numbers=("NCHW", "OIHW", "NCHW")
    )
    y = y + p["b"][None, :, None, None]
    return jax.nn.relu(y) if relu else y


def padded_size(width: int, levels: int, stem: int = 1) -> int:
    m = 2 ** (levels - 1) * stem
    return -(-width // m) * m


def logits(params, x, levels: int, stem: int = 1):
    """x: [N, C, H, W] -> pre-sigmoid mask [N, C_out, H, W]."""
    n, c, h, w = x.shape
    ph, pw = padded_size(h, levels, stem), padded_size(w, levels, stem)
    x = jnp.pad(x, ((0, 0), (0, 0), (0, ph - h), (0, pw - w)))
    if stem > 1:
        x = jax.lax.reduce_window(x, -jnp.inf, jax.lax.max, (1, 1, stem, stem), (1, 1, stem, stem), "VALID")
    skips = []
    for lvl in range(levels):
        if lvl > 0:
            x = jax.lax.reduce_window(x, -jnp.inf, jax.lax.max, (1, 1, 2, 2), (1, 1, 2, 2), "VALID")
        x = _conv(x, params[f"enc{lvl}a"])
        x = _conv(x, params[f"enc{lvl}b"])
        skips.append(x)
    for lvl in range(levels - 2, -1, -1):
        x = jnp.repeat(jnp.repeat(x, 2, axis=2), 2, axis=3)
        x = jnp.concatenate([x, skips[lvl]], axis=1)
        x = _conv(x, params[f"dec{lvl}a"])
        x = _conv(x, params[f"dec{lvl}b"])
    z = _conv(x, params["head"], relu=False)
    if stem > 1:
        z = jnp.repeat(jnp.repeat(z, stem, axis=2), stem, axis=3)
    return z[:, :, :h, :w]


def mask(params, x, levels: int, stem: int = 1):
    """x: [N, C, H, W] power in [0, 1] -> mask [N, C, H, W] in [0, 1]."""
    return jax.nn.sigmoid(logits(params, x, levels, stem))


def count(params) -> int:
    return int(sum(np.prod(v.shape) for p in params.values() for v in p.values()))
