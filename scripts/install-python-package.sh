#!/usr/bin/env bash
# Builds the radar_slam Python package (python/, pyo3 + maturin) and installs it into .venv.
#   scripts/install-python-package.sh           dev profile (opt-level 2, the tests' profile:
#                                               the dependencies in target/ are reused)
#   scripts/install-python-package.sh --release release profile (what `pip install ./python` does)
# Anyone else: `pip install ./python` (a Rust toolchain is needed); wheels:
# `(cd python && maturin build --release)`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-python.sh >/dev/null
profile=dev
if [ "${1:-}" = "--release" ]; then profile=release; fi
PATH="$(pwd)/.venv/bin:$PATH" CARGO_TARGET_DIR="$(pwd)/target" MATURIN_PEP517_ARGS="--profile $profile" \
    .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-build-isolation \
    --no-deps --force-reinstall ./python
echo "radar_slam installed into $(pwd)/.venv ($profile profile)"
