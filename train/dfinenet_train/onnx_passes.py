"""Graph rewrites applied to every exported graph so that tract runs it on its fast paths
(the graph-shape rules of the benchmark report; design §8a).

- ``constant_resize_scales``: PyTorch exports ``F.interpolate(size=...)`` as a ``Resize`` fed
  by a ``sizes`` tensor computed in the graph (Shape → Slice → Concat). tract keeps such a
  Resize generic and slow (a quarter of the shipped depth graph's time); with a constant
  ``scales`` input it lowers it to its own upsampling. With fixed input shapes the sizes are
  known, so the rewrite gives the same output, value for value, whenever the ratio is exact.

  python -m dfinenet_train.onnx_passes GRAPH.onnx [...]     (rewrites the files in place)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import onnx
from onnx import helper, numpy_helper, shape_inference


def _static_shapes(m: onnx.ModelProto) -> dict[str, list[int]]:
    inferred = shape_inference.infer_shapes(m, strict_mode=True, data_prop=True)
    shapes = {}
    for vi in list(inferred.graph.value_info) + list(inferred.graph.input) + list(inferred.graph.output):
        dims = vi.type.tensor_type.shape.dim
        if dims and all(d.HasField("dim_value") for d in dims):
            shapes[vi.name] = [d.dim_value for d in dims]
    return shapes


def _drop_dead_nodes(m: onnx.ModelProto) -> int:
    """Removes nodes whose outputs nothing uses (the Shape/Slice/Concat chains the rewrite
    orphaned); returns how many."""
    removed = 0
    while True:
        used = {i for n in m.graph.node for i in n.input} | {o.name for o in m.graph.output}
        dead = [n for n in m.graph.node if not any(o in used for o in n.output)]
        if not dead:
            return removed
        for n in dead:
            m.graph.node.remove(n)
        removed += len(dead)


def constant_resize_scales(m: onnx.ModelProto) -> int:
    """Rewrites every Resize whose `sizes` input is computed into one with constant integer
    `scales`; returns how many were rewritten. Raises if a ratio is not an exact integer
    (the rewrite would then change the output)."""
    shapes = _static_shapes(m)
    initialisers = {t.name for t in m.graph.initializer}
    rewritten = 0
    for n in m.graph.node:
        if n.op_type != "Resize" or len(n.input) < 4 or not n.input[3] or n.input[3] in initialisers:
            continue
        src, dst = shapes.get(n.input[0]), shapes.get(n.output[0])
        if src is None or dst is None or len(src) != len(dst):
            raise ValueError(f"{n.name}: Resize without static shapes ({src} → {dst}); fix the input shapes first")
        if any(d % s for s, d in zip(src, dst)):
            raise ValueError(f"{n.name}: {src} → {dst} is not an integer upsampling; constant scales would change it")
        scales = numpy_helper.from_array(np.array([d // s for s, d in zip(src, dst)], dtype=np.float32), f"{n.name}_scales")
        m.graph.initializer.append(scales)
        del n.input[2:]
        n.input.append(scales.name)
        rewritten += 1
    if rewritten:
        _drop_dead_nodes(m)
        onnx.checker.check_model(m, full_check=True)
    return rewritten


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m dfinenet_train.onnx_passes", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("graphs", nargs="+", type=Path)
    args = ap.parse_args(argv)
    for path in args.graphs:
        m = onnx.load(path)
        count = constant_resize_scales(m)
        if count:
            path.write_bytes(m.SerializeToString())
        print(f"{path}: {count} Resize node(s) given constant scales")


if __name__ == "__main__":
    main()
