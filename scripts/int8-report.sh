#!/usr/bin/env bash
# Reduced precision, measured (docs/latency.md, "int8"): both shipped graphs quantised to int8
# by ONNX Runtime's static quantiser (the convolutions in QDQ and in operator form, every op in
# QDQ form: benches/int8/quantize.py), then
#   1. speed: each graph in tract as the engine optimises it (`op_profile`, fixed memory, one
#      thread) — also with tract limited to AVX2+FMA — and in ONNX Runtime (1 thread), f32
#      against each int8 form;
#   2. accuracy: the Rust engine (`dfinenet run` + `dfinenet eval`) on each form, on two
#      sequences of the simulated test split and the real validation sequences
#      (train/real_data_sources.json), paper protocol and clean 7 % input;
# and writes benches/report/int8.{md,json} with the verdict: int8 is adopted only if it is
# faster than f32 in tract for both graphs and costs at most 5 % of depth RMSE.
# Calibration uses simulated frames of the training distribution (seed 100), nothing scored.
#
#   bash scripts/int8-report.sh                   (on an idle machine: ~15 min after the build)
#
# DFN_BENCH_BUILT=1 skips the release build (as scripts/bench-report.sh); DFN_INT8_FRAMES
# frames per scored sequence (default 20); DFN_REAL the real sequences' folder.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
export RUST_LOG="${RUST_LOG:-warn}"
if [ "${DFN_BENCH_BUILT:-0}" != 1 ]; then
  cargo build --release --workspace --locked --bin op_profile --bin dfinenet
fi
bin="$CARGO_TARGET_DIR/release"
python="$(bash scripts/setup-train.sh)"
frames="${DFN_INT8_FRAMES:-20}"
real="${DFN_REAL:-/var/tmp/dfinenet-real}"
avx2_only="-avx512f,-avx512vnni,-avx512fp16,-amx-int8,-amx-bf16"   # as scripts/bench-report.sh
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

"$bin/dfinenet" sim --out "$work/calibration" --frames 32 --seed 100 --scene room --motion handheld \
  --sensor paper --intrinsics fr1 >/dev/null
"$python" benches/int8/quantize.py --depth models/dfinenet-rt/depth.onnx --pose models/dfinenet-rt/pose.onnx \
  --frames-dir "$work/calibration" --out "$work/models" >/dev/null

forms=(f32 qdq qop qdq_all)
for form in "${forms[@]}"; do
  m="$work/models/$form"
  "$bin/op_profile" --depth "$m/depth.onnx" --pose "$m/pose.onnx" --runs 50 --json "$work/tract_$form.json" >/dev/null
  TRACT_CPU_ISA="$avx2_only" "$bin/op_profile" --depth "$m/depth.onnx" --pose "$m/pose.onnx" --runs 20 \
    --json "$work/tract_avx2_$form.json" >/dev/null
  "$python" benches/ort/op_profile.py "$m/depth.onnx" "$m/pose.onnx" --runs 50 --json "$work/ort_$form.json" >/dev/null
  echo "timed $form" >&2
done

# the test split's first two sequences, as scripts/model-card-eval.sh simulates them
sequences=()
for spec in "room 900 handheld" "corridor 900 handheld"; do
  read -r scene seed motion <<<"$spec"
  seq="$work/test/${scene}_${seed}_${motion}"
  "$bin/dfinenet" sim --out "$seq" --frames "$frames" --seed "$seed" --scene "$scene" --motion "$motion" \
    --sensor paper --intrinsics fr1 --moving 1 >/dev/null
  sequences+=("$seq")
done
for name in $("$python" -c 'import json; print(" ".join(s["name"] for s in json.load(open("train/real_data_sources.json")) if s["split"] == "validation" and s.get("layout") != "kitti_frames"))'); do
  if [ -f "$real/$name/rgb.txt" ]; then sequences+=("$real/$name"); else echo "no $real/$name: skipped" >&2; fi
done
for form in "${forms[@]}"; do
  for seq in "${sequences[@]}"; do
    for input in paper clean; do
      name="${form}__$(basename "$seq")__$input"
      "$bin/dfinenet" run --input "$seq" --out "$work/run_$name" --model "$work/models/$form" --corrupt "$input" \
        --seed 1 --frames "$frames" --quiet >/dev/null
      "$bin/dfinenet" eval --gt "$seq" --pred "$work/run_$name" --frames "$frames" --json "$work/eval_$name.json" >/dev/null
    done
  done
  echo "scored $form" >&2
done
"$python" benches/int8/report.py "$work" benches/report
