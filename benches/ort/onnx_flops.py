"""FLOPs of an ONNX graph (convolutions and matrix products: 2 per multiply-add; the
element-wise ops, a few % of these nets, are not counted) and this CPU's peak f32 rate."""

from __future__ import annotations

import os
import re

import onnx
from onnx import shape_inference


def graph_flops(path: str) -> float:
    m = shape_inference.infer_shapes(onnx.load(path))
    shapes = {}
    for v in list(m.graph.value_info) + list(m.graph.input) + list(m.graph.output):
        dims = [d.dim_value for d in v.type.tensor_type.shape.dim]
        shapes[v.name] = dims
    inits = {i.name: list(i.dims) for i in m.graph.initializer}
    # weights the exporter wrote as Constant nodes (fixed filters: the sample gain's box)
    inits.update({n.output[0]: list(a.t.dims) for n in m.graph.node if n.op_type == "Constant" for a in n.attribute if a.name == "value"})
    total = 0.0
    for n in m.graph.node:
        if n.op_type == "Conv":
            w = inits[n.input[1]]  # [Cout, Cin/groups, kh, kw]
            out = shapes[n.output[0]]  # [N, Cout, H, W]
            total += 2.0 * out[0] * out[1] * out[2] * out[3] * w[1] * w[2] * w[3]
        elif n.op_type in ("MatMul", "Gemm"):
            a, b = shapes.get(n.input[0]) or inits[n.input[0]], shapes.get(n.input[1]) or inits[n.input[1]]
            total += 2.0 * a[-2] * a[-1] * b[-1]
    return total


def cpu_peak_gflops() -> dict:
    """cores × f32 SIMD lanes × FMA issue per cycle × 2 flops × clock.

    Zen 1/Zen+ (AMD family 23, models < 0x30) execute a 256-bit FMA as two 128-bit halves:
    one 256-bit FMA per cycle per core; Zen 2+ and Intel cores since Haswell issue two.
    The clock is /proc/cpuinfo's "cpu MHz" (nominal under KVM: no turbo is assumed)."""
    info = open("/proc/cpuinfo").read()
    field = lambda k: re.search(rf"^{k}\s*:\s*(.+)$", info, re.M).group(1).strip()  # noqa: E731
    flags = field("flags").split()
    lanes = 16 if "avx512f" in flags else 8 if "avx2" in flags or "avx" in flags else 4
    fma = "fma" in flags
    family, model = int(field("cpu family")), int(field("model"))
    vendor = field("vendor_id")
    fma_units = 1 if (vendor == "AuthenticAMD" and family == 23 and model < 0x30) else 2
    mhz = float(field("cpu MHz"))
    cores = len(os.sched_getaffinity(0))
    per_cycle = lanes * (fma_units * 2 if fma else 2)
    return {
        "cpu": field("model name"),
        "cores": cores,
        "simd_lanes_f32": lanes,
        "fma_units": fma_units if fma else 0,
        "clock_ghz": mhz / 1000.0,
        "flops_per_cycle_per_core": per_cycle,
        "peak_gflops": cores * per_cycle * mhz / 1000.0,
        "assumption": "Zen1 family 23 model<0x30: one 256-bit FMA/cycle; others two; nominal clock",
    }
