#!/usr/bin/env bash
# The project's test command (README): sets up everything on a fresh machine, then runs the suite.
#   scripts/test.sh            Python env + cargo test --workspace + the radar_slam package
#                              (built, installed into .venv, pytest) + pytest of training/
#   scripts/test.sh --lint     also cargo fmt --check and clippy -D warnings
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-python.sh
if [ "${1:-}" = "--lint" ]; then
    cargo fmt --all -- --check
    cargo clippy --workspace --all-targets --locked -- -D warnings
fi
# Tests locate the real Oxford sample at ../shared/data/oxford (or RADAR_SLAM_OXFORD).
cargo test --workspace --locked
# The radar_slam Python package (python/, pyo3): maturin builds it with the dev profile into
# target/, so it reuses the dependencies the tests just built; then its tests (parity with the
# binary cargo test built, the Ray batch on a local 2-CPU instance).
bash scripts/install-python-package.sh
# (run from the root: inside python/ the source folder would shadow the installed package)
RADAR_SLAM_BIN="${RADAR_SLAM_BIN:-$(pwd)/target/debug/radar-slam}" \
    .venv/bin/python -m pytest -q -p no:cacheprovider python/tests
# The training package's tests (seconds; they use the radar-slam binary cargo test just built).
# Threads limited so they share the machine; pytest's exit status is the script's.
cd training
XLA_FLAGS="${XLA_FLAGS:---xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1}" \
    OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" \
    RADAR_SLAM_BIN="${RADAR_SLAM_BIN:-$(pwd)/../target/debug/radar-slam}" \
    ../.venv/bin/python -m pytest -q -p no:cacheprovider
