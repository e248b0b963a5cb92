#!/usr/bin/env bash
# The pose on the training sequences that the pose refinement's constants were chosen on
# (runtime/src/align/, docs/design.md §3 "Pose refinement"): paper-protocol input (seed 1;
# DFN_POSE_CORRUPT=clean, lidar64, tof, … for another of `dfinenet run --corrupt`'s models),
# `dfinenet run` then `dfinenet eval`, one line per sequence with the RPE per frame
# (translation mm / rotation deg) of ours, identity, the constant-velocity prior from our own
# past and from the true past, and our path scale. Never the held-out or reserved sequences:
# five simulated 120-frame runs from training seeds (the street's seed 120 is not a test seed
# either) and 300 frames of 7-Scenes redkitchen train (python -m dfinenet_train.real_data).
#
#   bash scripts/pose-training-eval.sh [OUT_DIR]   (default /var/tmp/dfinenet-pose-train)
#
# About 2 min on 2 cores after the simulation (DFINENET_BIN: the binary, default the dev build).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
bin="${DFINENET_BIN:-$CARGO_TARGET_DIR/debug/dfinenet}"
[ -x "$bin" ] || { echo "no $bin: cargo build --workspace --all-targets --locked" >&2; exit 1; }
out="${1:-/var/tmp/dfinenet-pose-train}"
real="${DFN_REAL:-/var/tmp/dfinenet-real}"
corrupt="${DFN_POSE_CORRUPT:-paper}"
export RUST_LOG="${RUST_LOG:-warn}"
mkdir -p "$out"
seqs=()
for spec in "room 100 handheld" "room 102 aerial" "corridor 106 handheld" "corridor 110 ground" "street 120 handheld"; do
  read -r scene seed motion <<<"$spec"
  seq="$out/sim/${scene}_${seed}_${motion}"
  [ -f "$seq/groundtruth.txt" ] || "$bin" sim --out "$seq" --frames 120 --seed "$seed" --scene "$scene" \
    --motion "$motion" --sensor paper --intrinsics fr1 >/dev/null
  seqs+=("$seq 120")
done
if [ -f "$real/7scenes_redkitchen_train/rgb.txt" ]; then
  seqs+=("$real/7scenes_redkitchen_train 300")
else
  echo "no $real/7scenes_redkitchen_train (python -m dfinenet_train.real_data 7scenes_redkitchen_train): skipped" >&2
fi
one() { # sequence frames
  local name; name=$(basename "$1")
  "$bin" run --input "$1" --out "$out/run_$name" --model models/dfinenet-rt --corrupt "$corrupt" --seed 1 --frames "$2" --quiet >/dev/null &&
    "$bin" eval --gt "$1" --pred "$out/run_$name" --frames "$2" --json "$out/eval_$name.json" >/dev/null &&
    python3 - "$out/eval_$name.json" "$name" <<'EOF'
import json, sys
o = json.load(open(sys.argv[1]))["ours"]
cell = lambda k: f"{o[k]['rpe_trans_rmse_m'] * 1000:.2f}/{o[k]['rpe_rot_rmse_deg']:.3f}"
kinds = ("pose", "identity_pose", "constant_velocity_pose", "constant_velocity_truth_pose")
print(f"| {sys.argv[2]} | " + " | ".join(cell(k) for k in kinds) + f" | {o['pose']['path_scale']:.3f} |")
EOF
}
export -f one; export bin out corrupt
echo "| sequence | ours | identity | CV own | CV true | path scale |"
echo "|---|---|---|---|---|---:|"
printf '%s\n' "${seqs[@]}" | xargs -P 2 -L 1 bash -c 'one "$@"' _ | sort
