#!/usr/bin/env bash
# The project's test command (README "Tests"; .ci/run calls it): the Rust workspace's tests,
# then the training package's (train/tests, pytest), which use the `dfinenet` binary that
# the first step builds. One target directory and one Python environment are shared by every
# checkout on the machine: tract takes 10–20 min to build on 2 cores and PyTorch is ~6 GB.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
cargo test --workspace --locked "$@"
python="$(bash scripts/setup-train.sh)"
OMP_NUM_THREADS=2 "$python" -m pytest -q -p no:cacheprovider train/tests
