#!/usr/bin/env bash
# The demo (README's first command): builds the one binary it runs, `dfinenet`, in release
# (tract: 10–20 min on 2 cores the first time; shared target directory; the workspace's
# features are unified by workspace-hack/, so this build and every other reuse each other's
# tract), then `dfinenet demo`: the shipped model on a simulated held-out sequence —
# accuracy vs baselines, latency, pictures.
#   bash scripts/demo.sh [--out DIR] [--quick]
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
cargo build --release --locked -p dfinenet-cli --bin dfinenet
exec "$CARGO_TARGET_DIR/release/dfinenet" demo "$@"
