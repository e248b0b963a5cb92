#!/usr/bin/env python3
"""Quantises both graphs to int8 with ONNX Runtime's static quantiser, in its two formats:

- ``qdq``: QuantizeLinear/DequantizeLinear pairs around f32 ops (what ORT fuses into int8
  kernels, and what tract reads as f32 ops between quantise/dequantise);
- ``qop``: operator form: QLinearConv, with QuantizeLinear/DequantizeLinear at its edges.

Only convolutions (and matrix products) are quantised in these two: they are the graphs' FLOPs,
and tract cannot run the operator form of element-wise ops (QLinearMul is not implemented in
tract 0.23). A third form, ``qdq_all``, quantises every op ORT can (QDQ), the form in which ORT
keeps activations int8 from one op to the next.

Weights int8 per output channel, activations uint8 (u8·s8, the x86 fast path of both runtimes),
min/max calibration on the frames given — simulated frames of the training distribution, never
the test split, the real validation sequences or the reserved ones. Graph inputs and outputs
stay f32 and the contract's metadata is copied over, so the engine loads the result as it
loads the f32 model: ``OUT/<format>/{depth,pose}.onnx`` is a model folder for ``dfinenet run
--model``.

  python benches/int8/quantize.py --depth D.onnx --pose P.onnx --frames-dir SIM_DIR --out OUT
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import onnx
from onnxruntime.quantization import CalibrationDataReader, CalibrationMethod, QuantFormat, QuantType, quantize_static

# the runtime's preprocessing, as the ORT side-by-side bench reproduces it
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ort"))
from side_by_side import load_inputs  # noqa: E402

# form: (ORT format, op types to quantise; None: every op ORT can)
FORMS = {
    "qdq": (QuantFormat.QDQ, ["Conv", "MatMul"]),
    "qop": (QuantFormat.QOperator, ["Conv", "MatMul"]),
    "qdq_all": (QuantFormat.QDQ, None),
}


class Feeds(CalibrationDataReader):
    """The calibration inputs of one graph, one frame at a time."""

    def __init__(self, feeds: list[dict]):
        self._it = iter(feeds)

    def get_next(self):
        return next(self._it, None)


def quantize(src: Path, dst: Path, feeds: list[dict], fmt: QuantFormat, ops: list[str] | None) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    quantize_static(
        str(src),
        str(dst),
        Feeds(feeds),
        quant_format=fmt,
        per_channel=True,
        activation_type=QuantType.QUInt8,
        weight_type=QuantType.QInt8,
        calibrate_method=CalibrationMethod.MinMax,
        op_types_to_quantize=ops,
    )
    # the engine reads the model contract from the metadata: keep it whatever the quantiser did
    model, source = onnx.load(str(dst)), onnx.load(str(src))
    del model.metadata_props[:]
    model.metadata_props.extend(source.metadata_props)
    onnx.save(model, str(dst))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--depth", type=Path, required=True)
    ap.add_argument("--pose", type=Path, required=True)
    ap.add_argument("--frames-dir", type=Path, required=True, help="a simulated TUM folder with sparse_paper/")
    ap.add_argument("--frames", type=int, default=32, help="calibration frames")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    inputs = load_inputs(args.frames_dir, str(args.depth), str(args.pose), args.frames)
    depth_feeds, pose_feeds = [d for d, _ in inputs], [p for _, p in inputs]
    f32 = args.out / "f32"
    f32.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(args.depth, f32 / "depth.onnx")
    shutil.copyfile(args.pose, f32 / "pose.onnx")
    for name, (fmt, ops) in FORMS.items():
        quantize(args.depth, args.out / name / "depth.onnx", depth_feeds, fmt, ops)
        quantize(args.pose, args.out / name / "pose.onnx", pose_feeds, fmt, ops)
        print(f"{name}: {args.out / name}")


if __name__ == "__main__":
    main()
