#!/usr/bin/env bash
# Installs what the tests and CI need beyond the Rust toolchain, only where it is missing:
# gcc/g++, valgrind, cmake and pkg-config (the C ABI and install tests), Python packages that regenerate the fixtures and
# latency candidates (onnx, onnxruntime, numpy, scipy; pinned). Idempotent; safe to rerun.
set -euo pipefail
cd "$(dirname "$0")/.."

missing=()
for tool in gcc g++ valgrind cmake pkg-config; do
  command -v "$tool" >/dev/null 2>&1 || missing+=("$tool")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]} (Debian packages)"
  pkgs=()
  for tool in "${missing[@]}"; do
    case "$tool" in
      gcc) pkgs+=(gcc) ;;
      g++) pkgs+=(g++) ;;
      valgrind) pkgs+=(valgrind) ;;
      cmake) pkgs+=(cmake) ;;
      pkg-config) pkgs+=(pkg-config) ;;
    esac
  done
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${pkgs[@]}"
fi

# stb_image decodes PNG/JPEG in the live example's C++ camera (examples/live/camera.cpp).
if [ ! -f /usr/include/stb/stb_image.h ]; then
  echo "setup: installing libstb-dev (Debian package)"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libstb-dev
fi

if ! python3 -c "import onnx, onnxruntime, numpy, scipy" >/dev/null 2>&1; then
  echo "setup: installing the fixture generator's Python packages"
fi
python3 -m pip install --quiet --disable-pip-version-check -r tests/fixtures/requirements.txt
echo "setup: ok"
