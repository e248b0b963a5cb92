#!/usr/bin/env bash
# Soak bench (not in CI; ≥ 10 minutes): builds the workspace and runs the `soak` binary
# (benches/src/bin/soak.rs): dfinenet-service with 3 client processes at 30 Hz and an
# observer, clients SIGKILLed and restarted at seeded random times, the service killed and
# restarted half-way; service RSS and fixed-memory statistics sampled; the report goes to
# benches/report/soak.md (docs/testing.md, "Soak"). Arguments go to `soak` (--help).
#
#   bash scripts/soak.sh                      # shipped model, 10 minutes, dev build
#   bash scripts/soak.sh --fixture --minutes 2 --report /tmp/soak.md
#   SOAK_PROFILE=release bash scripts/soak.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
profile="${SOAK_PROFILE:-debug}"
# The whole workspace, never one package: `-p` unifies dependency features differently and
# rebuilds tract.
if [ "$profile" = release ]; then
  cargo build --release --workspace --bins --locked
else
  cargo build --workspace --all-targets --locked
fi
exec "$CARGO_TARGET_DIR/$profile/soak" "$@"
