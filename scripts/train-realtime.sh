#!/usr/bin/env bash
# How models/dfinenet-rt was trained, as one reproducible recipe (CPU, 2 cores: ~70 min of
# training). Heavy: not part of CI. Needs the dfinenet binary (cargo build --workspace).
#
#   bash scripts/train-realtime.sh [WORK_DIR]      (default /var/tmp/dfinenet-train)
#
# Stage 1 (3000 steps): 12 indoor sequences rendered at the model's 320×240 (TUM fr1 optics
#   halved), sparse input corrupted at that resolution.
# Stage 2 (2500 steps, from stage 1's weights): the same 12 places rendered at 640×480 (fr1),
#   sparse input corrupted at 640×480 and reduced to 320×240 by the runtime's own rule, so the
#   net sees deployment's input density and the bias of the nearest-surface reduction.
# Then export with a PyTorch reference for the parity tests.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
bin="${DFINENET_BIN:-$CARGO_TARGET_DIR/debug/dfinenet}"
work="${1:-/var/tmp/dfinenet-train}"
python="$(bash scripts/setup-train.sh)"
export OMP_NUM_THREADS=2
export PYTHONPATH="$PWD/train${PYTHONPATH:+:$PYTHONPATH}"  # the dfinenet_train package

# seeds 100–105 rooms, 106–111 corridors; motions handheld, aerial, ground (two seeds each);
# every third sequence has 2 moving objects. Test seeds (scripts/model-card-eval.sh) are 900+.
simulate() { # out_root frames intrinsics
  local i=0
  for scene in room corridor; do for motion in handheld aerial ground; do for rep in 0 1; do
    local seed=$((100 + i)); i=$((i + 1)); local moving=$(( (i % 3 == 0) ? 2 : 0 ))
    local out="$1/${scene}_${motion}_$seed"
    [ -f "$out/groundtruth.txt" ] || "$bin" sim --out "$out" --frames "$2" --seed "$seed" --scene "$scene" \
      --motion "$motion" --sensor paper,stereo,tof --intrinsics "$3" --moving "$moving" >/dev/null
  done; done; done
}
simulate "$work/data320" 200 320,240,258.65,258.25,159.05,127.4
simulate "$work/data640" 150 fr1

"$python" -m dfinenet_train.train --data "$work"/data320/* --out "$work/stage1" --steps 3000 --batch 8 --threads 2 --resume
"$python" -m dfinenet_train.train --data "$work"/data640/* --out "$work/stage2" --init "$work/stage1/last.pt" \
  --steps 2500 --batch 8 --threads 2 --resume
"$python" -m dfinenet_train.export --checkpoint "$work/stage2/last.pt" --out models/dfinenet-rt \
  --reference-sequence "$work/data320/room_handheld_100" \
  --training-data "dfinenet sim: 12 indoor sequences (rooms seeds 100-105, corridors 106-111), stage 1 3000 steps at 320x240, stage 2 2500 steps at 640x480 through the runtime's reduction; sensor mix around the paper protocol"
