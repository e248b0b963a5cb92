#!/usr/bin/env python3
"""ONNX Runtime's own per-op profile of a graph, to set beside tract's (`op_profile`): one
intra-op thread (tract's profile is one thread too), the CPU provider, deterministic inputs of
the contract's shapes, `enable_profiling`; medians per node over the timed runs, summed per op.

  python benches/ort/op_profile.py GRAPH.onnx [--runs 100] [--warmup 20] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np
import onnxruntime as ort


def inputs_for(session: ort.InferenceSession) -> dict[str, np.ndarray]:
    feeds = {}
    for i in session.get_inputs():
        n = int(np.prod(i.shape))
        if i.name == "sparse":  # about 7 % of pixels set, as in the paper's protocol
            v = np.where(np.arange(n) % 14 == 0, 0.1 + (np.arange(n) % 97) * 0.002, 0.0)
        else:
            v = ((np.arange(n) * 7919) % 511) / 255.0 - 1.0
        feeds[i.name] = v.astype(np.float32).reshape(i.shape)
    return feeds


def profile(graph: Path, warmup: int, runs: int) -> dict:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    with tempfile.TemporaryDirectory() as tmp:
        opts.enable_profiling = True
        opts.profile_file_prefix = os.path.join(tmp, "ort")
        s = ort.InferenceSession(str(graph), opts, providers=["CPUExecutionProvider"])
        feeds = inputs_for(s)
        for _ in range(warmup + runs):
            s.run(None, feeds)
        events = json.loads(Path(s.end_profiling()).read_text())
    per_node: dict[str, list[float]] = defaultdict(list)
    op_of: dict[str, str] = {}
    whole: list[float] = []
    for e in events:
        if e.get("cat") == "Node" and e["name"].endswith("_kernel_time"):
            node = e["name"][: -len("_kernel_time")]
            per_node[node].append(e["dur"] / 1e3)
            op_of[node] = e["args"].get("op_name", "?")
        elif e.get("cat") == "Session" and e["name"] == "model_run":
            whole.append(e["dur"] / 1e3)
    nodes = []
    for node, times in per_node.items():
        timed = times[warmup:] if len(times) > warmup else times
        nodes.append({"name": node, "op": op_of[node], "median_ms": statistics.median(timed)})
    total = sum(n["median_ms"] for n in nodes)
    by_op: dict[str, list] = defaultdict(lambda: [0, 0.0])
    for n in nodes:
        by_op[n["op"]][0] += 1
        by_op[n["op"]][1] += n["median_ms"]
    return {
        "graph": str(graph),
        "onnxruntime": ort.__version__,
        "runs": runs,
        "run_median_ms": statistics.median(whole[warmup:] or whole),
        "node_total_ms": total,
        "by_op": sorted(({"op": k, "nodes": v[0], "ms": v[1], "share": v[1] / total if total else 0.0} for k, v in by_op.items()), key=lambda o: -o["ms"]),
        "nodes": sorted(nodes, key=lambda n: -n["median_ms"]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("graphs", nargs="+", type=Path)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    out = [profile(g, args.warmup, args.runs) for g in args.graphs]
    for p in out:
        print(f"### ORT {p['onnxruntime']}, {Path(p['graph']).name}: {p['run_median_ms']:.2f} ms per run (median of {p['runs']}, 1 thread)\n")
        print("| op | nodes | ms | share |\n|---|---:|---:|---:|")
        for o in p["by_op"]:
            print(f"| {o['op']} | {o['nodes']} | {o['ms']:.2f} | {100 * o['share']:.0f} % |")
        print()
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
