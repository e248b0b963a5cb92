#!/usr/bin/env bash
# The model card's accuracy figures (models/dfinenet-rt/MODEL_CARD.md), reproducibly:
# simulates the held-out synthetic test split (seeds and scenes the training never saw),
# runs the shipped model through the Rust engine (`dfinenet run`), and scores it and the
# classical baselines on the very same sparse input with `dfinenet eval`, under the paper
# protocol (7 %, σ = 0.5·D) and with clean sparse input (7 %, no noise).
#
#   bash scripts/model-card-eval.sh [OUT_DIR]     (default /var/tmp/dfinenet-model-card)
#
# Writes OUT_DIR/eval_<sequence>_<input>.json and prints/writes OUT_DIR/summary.md.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
bin="${DFINENET_BIN:-$CARGO_TARGET_DIR/release/dfinenet}"
[ -x "$bin" ] || { echo "no $bin: cargo build --release --workspace --bins --locked" >&2; exit 1; }
out="${1:-/var/tmp/dfinenet-model-card}"
mkdir -p "$out"

# scene seed motion: the test split (training used seeds 100–116, see MODEL_CARD.md)
split=("room 900 handheld" "room 901 aerial" "corridor 900 handheld" "corridor 901 ground" "street 900 handheld")
for spec in "${split[@]}"; do
  read -r scene seed motion <<<"$spec"
  seq="$out/test/${scene}_${seed}_${motion}"
  [ -f "$seq/groundtruth.txt" ] || "$bin" sim --out "$seq" --frames 60 --seed "$seed" --scene "$scene" \
    --motion "$motion" --sensor paper --intrinsics fr1 --moving 1 >/dev/null
  for input in paper clean; do
    name="$(basename "$seq")_$input"
    "$bin" run --input "$seq" --out "$out/run_$name" --corrupt "$input" --seed 1 --quiet >/dev/null
    "$bin" eval --gt "$seq" --pred "$out/run_$name" --baselines --json "$out/eval_$name.json" >/dev/null
    echo "scored $name" >&2
  done
done
python3 scripts/model_card_table.py "$out" | tee "$out/summary.md"
