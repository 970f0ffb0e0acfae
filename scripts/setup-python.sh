#!/usr/bin/env bash
# Creates the project's Python environment in .venv (idempotent).
#   scripts/setup-python.sh           test requirements (numpy, onnx, onnxruntime, mcap) and the
#                                     training package's (jax CPU, optax, pillow, pytest:
#                                     scripts/requirements-train.txt, ~100 MB of wheels)
#   scripts/setup-python.sh --bench   plus the peers used by benchmarks (OpenCV, GTSAM)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
stamp=.venv/.installed-$(cat scripts/requirements.txt scripts/requirements-train.txt | cksum | cut -d' ' -f1)
if [ ! -f "$stamp" ]; then
    .venv/bin/python -m pip install --quiet --disable-pip-version-check \
        -r scripts/requirements.txt -r scripts/requirements-train.txt
    touch "$stamp"
fi
if [ "${1:-}" = "--bench" ]; then
    .venv/bin/python -m pip install --quiet --disable-pip-version-check -r scripts/requirements-bench.txt
fi
echo "python environment ready: $(pwd)/.venv"
