#!/usr/bin/env python3
"""Random-weight ONNX graphs with the architecture of a real-time DFineNet candidate.

Latency does not depend on the weights, so these let the latency benchmark (and the model
design) measure what tract does with an architecture before anyone trains it. They follow
the model contract (design §4) exactly, metadata included, so the engine loads them as it
would a trained export. The trained model (train/, models/) replaces them in the benchmark.

  python3 benches/models/make_candidates.py [--depth-size 240x320] [--pose-size 120x160] [--width 1.0]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from onnx import TensorProto, helper, numpy_helper

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tests" / "fixtures"))
import make_fixtures as fx  # noqa: E402  (Builder, metadata and the contract constants)


def conv_bn_relu(b: fx.Builder, x: str, cin: int, cout: int, k: int = 3, stride: int = 1) -> str:
    # BatchNorm is folded into the conv at export; a plain conv + ReLU is what tract runs
    return b.op("Relu", [b.conv(x, cin, cout, k, stride)])


UPSAMPLE_MODE = "nearest"


def upsample2(b: fx.Builder, x: str) -> str:
    scales = b.const(np.array([1.0, 1.0, 2.0, 2.0], dtype=np.float32), "scales")
    if UPSAMPLE_MODE == "nearest":
        return b.op("Resize", [x, "", scales], mode="nearest")
    return b.op("Resize", [x, "", scales], mode="linear", coordinate_transformation_mode="half_pixel")


def depth_graph(h: int, w: int, width: float, meta: dict, full_res_conv: bool = True) -> "onnx.ModelProto":
    c = [max(8, int(round(v * width))) for v in (16, 24, 32, 48, 64)]
    b = fx.Builder(seed=20)
    # separate first convolutions for RGB and sparse depth (Ma et al.), strided stem
    r = conv_bn_relu(b, "rgb", 3, c[0], 3, 2)  # 1/2
    s = conv_bn_relu(b, "sparse", 1, c[0] // 2, 3, 2)
    x = b.op("Concat", [r, s], axis=1)
    e1 = conv_bn_relu(b, x, c[0] + c[0] // 2, c[1], 3, 2)  # 1/4
    e2 = conv_bn_relu(b, conv_bn_relu(b, e1, c[1], c[2], 3, 2), c[2], c[2])  # 1/8
    e3 = conv_bn_relu(b, conv_bn_relu(b, e2, c[2], c[4], 3, 2), c[4], c[4])  # 1/16 (240×320 → 15×20)
    # decoder: upsample ×2, 1×1 to the skip's width, add, 3×3
    def up(x: str, cin: int, skip: str, cskip: int, conv3: bool = True) -> str:
        # 1×1 first (fewer channels to upsample), then ×2, add the skip, refine with a 3×3
        u = upsample2(b, b.conv(x, cin, cskip, 1))
        u = b.op("Relu", [b.op("Add", [u, skip])])
        return conv_bn_relu(b, u, cskip, cskip) if conv3 else u
    d2 = up(e3, c[4], e2, c[2])
    d1 = up(d2, c[2], e1, c[1])
    d0 = up(d1, c[1], x, c[0] + c[0] // 2, conv3=full_res_conv)  # 1/2
    head = b.conv(d0, c[0] + c[0] // 2, 1, 3)  # 1 channel at 1/2
    head = upsample2(b, head)  # full resolution
    # output head inside the graph: depth = 0.1 + 10·sigmoid(x) metres
    x = b.op("Mul", [b.op("Sigmoid", [head]), b.const(np.array(10.0, dtype=np.float32), "max_depth")])
    b.op("Add", [x, b.const(np.array(0.1, dtype=np.float32), "floor")], out="depth")
    inputs = [
        helper.make_tensor_value_info("rgb", TensorProto.FLOAT, [1, 3, h, w]),
        helper.make_tensor_value_info("sparse", TensorProto.FLOAT, [1, 1, h, w]),
    ]
    outputs = [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, 1, h, w])]
    return fx.make_model(b, inputs, outputs, meta, "dfinenet_realtime_depth_candidate")


def pose_graph(h: int, w: int, width: float, meta: dict) -> "onnx.ModelProto":
    c = [max(8, int(round(v * width))) for v in (16, 32, 48, 64, 96, 128)]
    b = fx.Builder(seed=21)
    x = conv_bn_relu(b, "frames", 6, c[0], 3, 2)
    for cin, cout in zip(c[:-1], c[1:]):
        x = conv_bn_relu(b, x, cin, cout, 3, 2)
    p = b.conv(x, c[-1], 6, 1)
    p = b.op("GlobalAveragePool", [p])
    p = b.op("Reshape", [p, b.const(np.array([1, 6], dtype=np.int64), "shape")])
    b.op("Mul", [p, b.const(np.array(0.01, dtype=np.float32), "pose_scale")], out="pose")
    inputs = [helper.make_tensor_value_info("frames", TensorProto.FLOAT, [1, 6, h, w])]
    outputs = [helper.make_tensor_value_info("pose", TensorProto.FLOAT, [1, 6])]
    return fx.make_model(b, inputs, outputs, meta, "dfinenet_realtime_pose_candidate")


def main() -> None:
    global UPSAMPLE_MODE
    ap = argparse.ArgumentParser()
    ap.add_argument("--depth-size", default="240x320", help="HxW of the depth graph")
    ap.add_argument("--pose-size", default="120x160", help="hxw of the pose graph")
    ap.add_argument("--width", type=float, default=1.0, help="channel multiplier")
    ap.add_argument("--out", default=str(HERE), help="output folder")
    ap.add_argument("--upsample", default="nearest", choices=["linear", "nearest"], help="nearest: tract's bilinear Resize cost 8 ms of a 33 ms frame")
    ap.add_argument("--no-half-res-conv", action="store_true", help="skip the 3×3 refinement at 1/2 resolution")
    a = ap.parse_args()
    UPSAMPLE_MODE = a.upsample
    dh, dw = (int(v) for v in a.depth_size.split("x"))
    ph, pw = (int(v) for v in a.pose_size.split("x"))
    fx.DEPTH_H, fx.DEPTH_W, fx.POSE_H, fx.POSE_W = dh, dw, ph, pw
    overrides = {"dfinenet.training_data": "none (random weights: latency candidate)", "dfinenet.git_revision": "candidate"}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "candidate_depth.onnx").write_bytes(depth_graph(dh, dw, a.width, fx.metadata("depth", **overrides), full_res_conv=not a.no_half_res_conv).SerializeToString())
    (out / "candidate_pose.onnx").write_bytes(pose_graph(ph, pw, a.width, fx.metadata("pose", **overrides)).SerializeToString())
    print(f"wrote candidate_depth.onnx ({dh}x{dw}) and candidate_pose.onnx ({ph}x{pw}) to {out}")


if __name__ == "__main__":
    main()
