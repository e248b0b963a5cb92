#!/usr/bin/env bash
# The whole benchmark set in one invocation, on an otherwise idle machine: the latency binary
# (Rust API flat and at camera rate, C API flat, all on fixed memory; Rust flat on the system
# allocator) on the shipped model, the shared-memory transport overhead (service loop + client
# over iceoryx2), ONNX Runtime on the same
# graphs and frames (sequential 2 threads; 2 concurrent sessions × 1 thread), FLOPs and peak;
# writes benches/report/latest.{json,md} (committed; the README quotes it).
#
#   bash scripts/bench-report.sh [FRAMES]     (default 1000 measured frames per run)
#
# Criterion's per-stage benches are separate: cargo bench -p dfinenet-benches (they compile
# the bench profile, a second release build of tract).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
frames="${1:-1000}"
cargo build --release --workspace --bins --locked
bin="$CARGO_TARGET_DIR/release"
python="$(bash scripts/setup-train.sh)"
run=$(mktemp -d)
trap 'rm -rf "$run"' EXIT
"$bin/dfinenet" sim --out "$run/frames" --frames 16 --seed 77 --scene room --motion handheld \
  --sensor paper --intrinsics fr1 >/dev/null
# A run over its budget prints FAIL and exits 1; the report is still written (with the FAIL in
# it) and this script then exits 1.
verdict=0
"$bin/latency" --api rust --pace flat --frames "$frames" --json "$run/latency_rust_flat.json" || verdict=1
"$bin/latency" --api rust --pace camera --frames "$frames" --json "$run/latency_rust_camera.json" || verdict=1
"$bin/latency" --api c --pace flat --frames "$frames" --json "$run/latency_c_flat.json" || verdict=1
"$bin/latency" --api rust --pace flat --memory system --frames "$frames" --json "$run/latency_rust_flat_system.json" || verdict=1
"$bin/transport" --frames "$frames" --json "$run/transport.json" || verdict=1
"$python" benches/ort/side_by_side.py --depth models/dfinenet-rt/depth.onnx --pose models/dfinenet-rt/pose.onnx \
  --frames-dir "$run/frames" --frames "$frames" --json "$run/ort.json"
"$python" benches/ort/report.py "$run" benches/report
exit "$verdict"
