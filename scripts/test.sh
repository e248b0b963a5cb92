#!/usr/bin/env bash
# The project's test command (README "Tests"; .ci/run calls it).
# One target directory is shared by every checkout on the machine: tract takes 10–20 min
# to build on 2 cores, and cargo's fingerprints keep shared artefacts correct.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
cargo test --workspace --locked "$@"
