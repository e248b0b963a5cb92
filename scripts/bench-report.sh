#!/usr/bin/env bash
# The whole benchmark set in one invocation, on an otherwise idle machine: the per-op profile
# of both graphs in tract and in ONNX Runtime (one thread each); the latency binary (Rust API
# flat and at camera rate, C API flat, all on fixed memory; Rust flat on the system allocator;
# Rust flat with tract limited to AVX2+FMA, a stand-in for smaller flight computers), each
# line in several runs (benches/latency_budget.json: PASS only if every run's p99 is within
# the budget less its headroom); the shared-memory transport (service loop + client over
# iceoryx2); ONNX Runtime on the same graphs and frames (sequential 2 threads; 2 concurrent
# sessions × 1 thread), FLOPs and peak; writes benches/report/latest.{json,md} (committed;
# the README links it).
#
#   bash scripts/bench-report.sh [FRAMES [RUNS]]   (default 1000 measured frames, 5 runs per line)
#
# DFN_REPORT_NAME=NAME writes benches/report/NAME.{json,md} instead: the report of a second
# kind of machine kept beside the reference one (docs/latency.md, "Machines").
#
# Criterion's per-stage benches are separate: cargo bench -p dfinenet-benches (they compile
# the bench profile, a second release build of tract).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
frames="${1:-1000}"
runs="${2:-5}"
# tract without AVX-512 (and AMX): its AVX2+FMA kernels, as on smaller x86 flight computers
avx2_only="-avx512f,-avx512vnni,-avx512fp16,-amx-int8,-amx-bf16"
# Only the binaries run below (each is a thin-LTO link of minutes); --workspace keeps the
# features unified as for every other build, so nothing else is rebuilt.
# DFN_BENCH_BUILT=1 runs the binaries already built (say, of a commit whose later changes do
# not touch the frame path) without building; the report names the commit either way.
if [ "${DFN_BENCH_BUILT:-0}" != 1 ]; then
  cargo build --release --workspace --locked --bin latency --bin transport --bin op_profile --bin dfinenet
fi
bin="$CARGO_TARGET_DIR/release"
python="$(bash scripts/setup-train.sh)"
run=$(mktemp -d)
trap 'rm -rf "$run"' EXIT
"$bin/dfinenet" sim --out "$run/frames" --frames 16 --seed 77 --scene room --motion handheld \
  --sensor paper --intrinsics fr1 >/dev/null
# A run over its budget prints FAIL and exits 1; the report is still written (with the FAIL in
# it) and this script then exits 1.
verdict=0
"$bin/op_profile" --json "$run/op_profile.json" >/dev/null
"$python" benches/ort/op_profile.py models/dfinenet-rt/depth.onnx models/dfinenet-rt/pose.onnx --json "$run/ort_op_profile.json" >/dev/null
lat() { "$bin/latency" --frames "$frames" --runs "$runs" "$@" || verdict=1; }
lat --api rust --pace flat --json "$run/latency_rust_flat.json"
lat --api rust --pace camera --json "$run/latency_rust_camera.json"
lat --api c --pace flat --json "$run/latency_c_flat.json"
lat --api rust --pace flat --memory system --json "$run/latency_rust_flat_system.json"
TRACT_CPU_ISA="$avx2_only" lat --api rust --pace flat --json "$run/latency_rust_flat_avx2.json"
"$bin/transport" --frames "$frames" --runs "$runs" --json "$run/transport.json" || verdict=1
"$python" benches/ort/side_by_side.py --depth models/dfinenet-rt/depth.onnx --pose models/dfinenet-rt/pose.onnx \
  --frames-dir "$run/frames" --frames "$frames" --json "$run/ort.json"
"$python" benches/ort/report.py "$run" benches/report "${DFN_REPORT_NAME:-latest}"
exit "$verdict"
