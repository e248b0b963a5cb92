#!/usr/bin/env bash
# Installs the training environment (train/requirements.txt: CPU-capable PyTorch from PyPI,
# onnx, onnxruntime, numpy, scipy, pillow, tqdm, pytest) into one virtual environment shared by
# every checkout, like the cargo target directory: PyPI's torch is a CUDA build, ~5.7 GB
# installed (about a minute from the registry here), so it is installed once and reused.
# Idempotent: does nothing when the pinned set is already there. Prints the venv's python.
#
#   bash scripts/setup-train.sh          # then: "$DFINENET_VENV/bin/python" -m dfinenet_train.train ...
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${DFINENET_VENV:-/var/tmp/dfinenet-venv}"
req=train/requirements.txt
stamp="$venv/.dfinenet-requirements"
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && cmp -s "$req" "$stamp"; then
  echo "setup-train: $venv is up to date" >&2
else
  echo "setup-train: installing $req into $venv (first time: ~6 GB, a minute or two)" >&2
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req"
  cp "$req" "$stamp"
fi
echo "$venv/bin/python"
