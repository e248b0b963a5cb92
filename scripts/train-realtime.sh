#!/usr/bin/env bash
# How models/dfinenet-rt was trained, as one reproducible recipe (CPU, 2 cores). Heavy: not
# part of CI. Needs the dfinenet binary (cargo build --release -p dfinenet-cli) and the bare git
# mirrors of the real sources in train/real_data_sources.json (DFN_MIRROR, default /work/.mirror).
#
#   bash scripts/train-realtime.sh [WORK_DIR]     (default /var/tmp/dfinenet-train)
#
# Data: 12 simulated indoor sequences at 640×480 (TUM fr1 optics), sparse input corrupted at
# 640×480 by the on-the-fly sensor mix and reduced to the model's 320×240 by the runtime's own
# block-mean rule; and the real sequences of split "train" (Kinect depth as supervision and as
# the source of the corrupted input), drawn for --real-share of the pairs. The real sequences of
# split "validation" are never read here. Six stages: 1200 steps; 900 more from its weights
# with a fresh optimiser (--init); then, from stage 2's exported graphs (--init-onnx, BatchNorm
# frozen), STAGE3_STEPS more with the fill-ratio loss; then, from stage 3's graphs, STAGE4_STEPS
# of configuration realtime-smooth (the smooth fill and the blend beside the pull-push fill;
# the blend starts at 0, so it starts as stage 3); then, from stage 4's graphs, STAGE5_STEPS of
# configuration realtime-gain (stage 4 followed by the sample gain, which has no weights: it
# starts as stage 4 with the gain applied); then, from stage 5's graphs, STAGE6_STEPS of the
# same configuration with the fill's coarse spread (a changed fill, no new weights) and wide
# holes in the sensor mix. Resumable: run it again to continue.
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
simulate "$work/data640" 150 fr1

real="$work/real"
"$python" -m dfinenet_train.real_data --mirror "${DFN_MIRROR:-/work/.mirror}" --out "$real" >/dev/null
train_real=$("$python" -c 'from dfinenet_train.real_data import sources; print(" ".join(s["name"] for s in sources("train") if "layout" in s))')

data=(--data "$work"/data640/* --real $(for n in $train_real; do echo "$real/$n"; done) --real-share 0.4)
"$python" -m dfinenet_train.train "${data[@]}" --out "$work/run" --steps 1200 --batch 8 --lr 2e-4 --threads 2 --resume
"$python" -m dfinenet_train.train "${data[@]}" --out "$work/run2" --init "$work/run/last.pt" --steps 900 --batch 8 \
  --lr 2e-4 --threads 2 --resume
training_data="dfinenet sim: 12 indoor sequences at 640x480 (rooms seeds 100-105, corridors 106-111) + real: $train_real (40 % of pairs); sensor mix (paper, clean, random density/noise, lidar, tof, stereo, vio, outliers), RGB augmentation"
[ -f "$work/stage2/depth.onnx" ] || "$python" -m dfinenet_train.export --checkpoint "$work/run2/last.pt" --out "$work/stage2" \
  --reference-sequence "$work/data640/room_handheld_100" --training-data "$training_data"
"$python" -m dfinenet_train.train "${data[@]}" --out "$work/run3" --init-onnx "$work/stage2" --steps "${STAGE3_STEPS:-2500}" \
  --batch 8 --lr 1e-4 --threads 2 --resume
stage3_data="$training_data; stage 3 from the stage-2 graphs with the fill-ratio loss"
[ -f "$work/stage3/depth.onnx" ] || "$python" -m dfinenet_train.export --checkpoint "$work/run3/last.pt" --out "$work/stage3" \
  --reference-sequence "$work/data640/room_handheld_100" --training-data "$stage3_data"
"$python" -m dfinenet_train.train "${data[@]}" --out "$work/run-smooth" --config realtime-smooth --init-onnx "$work/stage3" \
  --steps "${STAGE4_STEPS:-700}" --batch 8 --lr 1e-4 --threads 2 --resume
stage4_data="$stage3_data; stage 4 (realtime-smooth: smooth fill + blend) from the stage-3 graphs"
[ -f "$work/stage4/depth.onnx" ] || "$python" -m dfinenet_train.export --checkpoint "$work/run-smooth/last.pt" --out "$work/stage4" \
  --reference-sequence "$work/data640/room_handheld_100" --training-data "$stage4_data"
"$python" -m dfinenet_train.train "${data[@]}" --out "$work/run-gain" --config realtime-gain --init-onnx "$work/stage4" \
  --steps "${STAGE5_STEPS:-500}" --batch 8 --lr 1e-4 --threads 2 --resume
stage5_data="$stage4_data; stage 5 (realtime-gain: the sample gain after the net) from the stage-4 graphs"
[ -f "$work/stage5/depth.onnx" ] || "$python" -m dfinenet_train.export --checkpoint "$work/run-gain/last.pt" --out "$work/stage5" \
  --reference-sequence "$work/data640/room_handheld_100" --training-data "$stage5_data"
# the shipped graphs average the last three of its checkpoints kept 300 steps apart
stage6_steps="${STAGE6_STEPS:-1800}"
"$python" -m dfinenet_train.train "${data[@]}" --out "$work/run-spread" --config realtime-gain --init-onnx "$work/stage5" \
  --steps "$stage6_steps" --keep-every 300 --batch 8 --lr 1e-4 --threads 2 --resume
"$python" -m dfinenet_train.export --out models/dfinenet-rt \
  --checkpoint "$work/run-spread/step_$((stage6_steps - 600)).pt" "$work/run-spread/step_$((stage6_steps - 300)).pt" "$work/run-spread/step_$stage6_steps.pt" \
  --reference-sequence "$work/data640/room_handheld_100" \
  --training-data "$stage5_data; stage 6 (the fill's coarse spread over wide holes, wide holes in the sensor mix) from the stage-5 graphs"
