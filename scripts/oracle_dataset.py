"""Copies a simulated dataset written with `radar-slam simulate --labels`, zeroing every bin
the simulator labelled moving (label 2), to measure odometry with perfect moving-object
masking (their occlusion shadows stay). Usage:

    .venv/bin/python scripts/oracle_dataset.py <simulated dataset> <output folder>
"""

import os
import shutil
import sys

import numpy as np
from PIL import Image

META_COLUMNS = 11  # timestamp (8), encoder (2), valid (1): DESIGN.md section 2


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    src, dst = sys.argv[1], sys.argv[2]
    labels = os.path.join(src, "labels")
    if not os.path.isdir(labels):
        sys.exit(f"{src}: no labels/ folder (simulate it with --labels)")
    if os.path.exists(dst):
        sys.exit(f"{dst}: already exists")
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("radar", "labels"))
    os.makedirs(os.path.join(dst, "radar"))
    moving = total = 0
    for name in sorted(os.listdir(os.path.join(src, "radar"))):
        scan = np.array(Image.open(os.path.join(src, "radar", name)))
        label = np.array(Image.open(os.path.join(labels, name)))
        power = scan[:, META_COLUMNS:]
        if label.shape != power.shape:
            sys.exit(f"{name}: labels {label.shape} do not match the power {power.shape}")
        power[label == 2] = 0
        moving += int((label == 2).sum())
        total += label.size
        Image.fromarray(scan).save(os.path.join(dst, "radar", name))
    print(f"wrote {dst}: {moving} moving bins zeroed ({100 * moving / max(total, 1):.3f} %)")


if __name__ == "__main__":
    main()
