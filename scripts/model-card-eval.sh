#!/usr/bin/env bash
# The model card's accuracy figures (models/dfinenet-rt/MODEL_CARD.md), reproducibly:
# runs the shipped model through the Rust engine (`dfinenet run`) and scores it and the
# classical baselines on the very same sparse input with `dfinenet eval`, on
#   1. the held-out synthetic test split (seeds and scenes the training never saw), under the
#      paper protocol (7 %, σ = 0.5·D) and with clean sparse input (7 %, no noise);
#   2. the same indoor sequences with every other sensor model (lidar16/32/64, stereo, tof,
#      vio: a few hundred textured points);
#   3. the real validation sequences of train/real_data_sources.json (never trained on),
#      paper protocol, clean, 32-beam LiDAR, VIO points, ToF and stereo, when they have been extracted
#      (python -m dfinenet_train.real_data);
#   4. one real KITTI frame with its own LiDAR scan (a test), and two more held out for
#      validation (the kitti_frames source of train/real_data_sources.json);
#   5. the pose, paper protocol and clean 7 % (where the refinement's depth term runs), over
#      longer runs (no baselines): 300 frames of each real validation sequence, the 60
#      simulated frames of each test sequence.
# Two jobs at a time (the machine's two cores).
#
#   bash scripts/model-card-eval.sh [OUT_DIR]     (default /var/tmp/dfinenet-model-card)
#
# Frames per sequence: DFN_EVAL_FRAMES (test split, default 30), DFN_EVAL_SENSOR_FRAMES (per
# sensor, 10), DFN_EVAL_REAL_FRAMES (real, 60). Writes OUT_DIR/eval_<sequence>_<input>.json
# and prints/writes OUT_DIR/summary.md.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"
# The dev build (the one the tests build; tract and the baselines optimised) scores the same as
# a release build: accuracy is measured here, not speed.
bin="${DFINENET_BIN:-$CARGO_TARGET_DIR/debug/dfinenet}"
[ -x "$bin" ] || { echo "no $bin: cargo build --workspace --all-targets --locked" >&2; exit 1; }
out="${1:-/var/tmp/dfinenet-model-card}"
export RUST_LOG="${RUST_LOG:-warn}"
model="${DFINENET_MODEL:-models/dfinenet-rt}"   # the files the binary embeds; read from disk so a rebuild is not needed
mkdir -p "$out"

frames="${DFN_EVAL_FRAMES:-30}" sensor_frames="${DFN_EVAL_SENSOR_FRAMES:-10}" real_frames="${DFN_EVAL_REAL_FRAMES:-60}"
real="${DFN_REAL:-/var/tmp/dfinenet-real}"
jobs="$out/jobs.txt"; : >"$jobs"

sim_frames=60   # simulated per test sequence
# scene seed motion: the test split (training used seeds 100–111, see MODEL_CARD.md)
split=("room 900 handheld" "room 901 aerial" "corridor 900 handheld" "corridor 901 ground" "street 900 handheld")
for spec in "${split[@]}"; do
  read -r scene seed motion <<<"$spec"
  seq="$out/test/${scene}_${seed}_${motion}"
  [ -f "$seq/groundtruth.txt" ] || "$bin" sim --out "$seq" --frames "$sim_frames" --seed "$seed" --scene "$scene" \
    --motion "$motion" --sensor paper --intrinsics fr1 --moving 1 >/dev/null
  for input in paper clean; do echo "$seq $input $frames $(basename "$seq")" >>"$jobs"; done
  if [ "$scene" != street ]; then
    for input in lidar16 lidar32 lidar64 stereo tof vio; do echo "$seq $input $sensor_frames $(basename "$seq")" >>"$jobs"; done
  fi
done
for name in $(python3 -c 'import json; print(" ".join(s["name"] for s in json.load(open("train/real_data_sources.json")) if s["split"] == "validation" and s.get("layout") != "kitti_frames"))'); do
  if [ -f "$real/$name/rgb.txt" ]; then
    for input in paper clean lidar32 vio tof stereo; do echo "$real/$name $input $real_frames real_$name" >>"$jobs"; done
  else
    echo "no $real/$name (python -m dfinenet_train.real_data $name): skipped" >&2
  fi
done
score() { # sequence input frames name
  local name="$4_$2"
  "$bin" run --input "$1" --out "$out/run_$name" --model "$model" --corrupt "$2" --seed 1 --frames "$3" --quiet >/dev/null &&
    "$bin" eval --gt "$1" --pred "$out/run_$name" --baselines --frames "$3" --json "$out/eval_$name.json" >/dev/null ||
    { echo "FAILED $name" >&2; return 1; }
  echo "scored $name" >&2
}
export -f score; export bin out model
# A job that fails is named and the rest still run; the script then exits 1 after the summary,
# which would otherwise just lack that job's rows.
failed=0
xargs -P 2 -L 1 bash -c 'score "$@"' _ <"$jobs" || failed=1

# Pose over longer runs than the depth's (no baselines to compute, so cheap): paper-protocol
# input and clean 7 %, DFN_EVAL_POSE_FRAMES of each real validation sequence (default 300,
# 10 s at 30 Hz), every simulated frame of the test split. Writes OUT_DIR/pose_<sequence>.json
# (paper) and OUT_DIR/poseclean_<sequence>.json.
pose_frames="${DFN_EVAL_POSE_FRAMES:-300}"
pose() { # sequence frames name input
  local tag=pose; [ "$4" = paper ] || tag="pose$4"
  "$bin" run --input "$1" --out "$out/${tag}_run_$3" --model "$model" --corrupt "$4" --seed 1 --frames "$2" --quiet >/dev/null &&
    "$bin" eval --gt "$1" --pred "$out/${tag}_run_$3" --frames "$2" --json "$out/${tag}_$3.json" >/dev/null ||
    { echo "FAILED $tag $3" >&2; return 1; }
  echo "$tag $3" >&2
}
export -f pose
awk -v n="$pose_frames" -v m="$sim_frames" '$2 == "paper" { f = ($4 ~ /^real_/ ? n : m); print $1, f, $4, "paper"; print $1, f, $4, "clean" }' "$jobs" |
  xargs -r -P 2 -L 1 bash -c 'pose "$@"' _ || failed=1

# Real KITTI frames: the folder's own Velodyne scans as the sensor input, the classical
# baselines on the same samples. Writes OUT_DIR/eval_<name>_velodyne.json.
velodyne() { # folder name
  "$bin" run --input "$1" --out "$out/run_$2_velodyne" --model "$model" --sensor velodyne --quiet >/dev/null
  "$bin" eval --gt "$1" --pred "$out/run_$2_velodyne" --baselines --json "$out/eval_$2_velodyne.json" >/dev/null
  echo "scored $2_velodyne" >&2
}
# One real frame: KITTI depth completion 2011_09_26 drive 0001 frame 5 (CC BY-NC-SA; read in
# place from the shared data folder, never copied into the project), laid out as a one-frame
# TUM folder of symbolic links: RGB image_02, its projected Velodyne scan as the sensor input,
# the annotated ground truth as depth.
kitti="${DFINENET_KITTI:-$PWD/../shared/data/kitti_dc_2011_09_26_drive_0001_sync_0000000005}"
if [ -d "$kitti" ]; then
  k="$out/kitti_frame5"
  rm -rf "$k"; mkdir -p "$k/rgb" "$k/depth" "$k/sparse_velodyne"
  ln -s "$kitti/raw/2011_09_26/2011_09_26_drive_0001_sync/image_02/data/0000000005.png" "$k/rgb/0.000000.png"
  ln -s "$kitti/data_depth_annotated/train/2011_09_26_drive_0001_sync/proj_depth/groundtruth/image_02/0000000005.png" "$k/depth/0.000000.png"
  ln -s "$kitti/data_depth_velodyne/train/2011_09_26_drive_0001_sync/proj_depth/velodyne_raw/image_02/0000000005.png" "$k/sparse_velodyne/0.000000.png"
  echo "0.000000 rgb/0.000000.png" >"$k/rgb.txt"
  echo "0.000000 depth/0.000000.png" >"$k/depth.txt"
  printf 'width 1242\nheight 375\nfx 721.5377\nfy 721.5377\ncx 609.5593\ncy 172.8540\ndepth_factor 256\n' >"$k/calibration.txt"
  velodyne "$k" kitti
else
  echo "no KITTI frame at $kitti: skipped" >&2
fi
# Real KITTI frames held out for validation (train/real_data_sources.json, layout kitti_frames:
# two frames), the same way as the frame above.
kval="$real/kitti_zsdc_validation"
if [ -f "$kval/rgb.txt" ]; then
  velodyne "$kval" kittival
else
  echo "no $kval (python -m dfinenet_train.real_data kitti_zsdc_validation): skipped" >&2
fi
python3 scripts/model_card_table.py "$out" | tee "$out/summary.md"
if [ "$failed" != 0 ]; then
  echo "some jobs FAILED (above): summary.md lacks their rows" >&2
  exit 1
fi
