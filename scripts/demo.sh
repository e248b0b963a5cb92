#!/usr/bin/env bash
# The demo (README's first command): builds the release binaries once (tract: 10–20 min on
# 2 cores the first time; shared target directory), then `dfinenet demo`: the shipped model
# on a simulated held-out sequence — accuracy vs baselines, latency, pictures.
#   bash scripts/demo.sh [--out DIR] [--quick]
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
cargo build --release --workspace --bins --locked
exec "$CARGO_TARGET_DIR/release/dfinenet" demo "$@"
