#!/usr/bin/env bash
# The project's test command (README): sets up everything on a fresh machine, then runs the suite.
#   scripts/test.sh            Python env + cargo test --workspace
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
