#!/usr/bin/env python3
"""ONNX Runtime (CPU provider) on the same two graphs and the same frames as the latency
binary, in its best configurations for 2 cores:

- sequential: one process, depth then pose, each session with 2 intra-op threads;
- concurrent: two sessions of 1 intra-op thread each, depth and pose run at the same time
  on two Python threads (ORT releases the GIL inside run()), frame time = both done.

Inputs: the latency binary's frames (simulated room, seed 77, TUM fr1 640×480, paper sensor:
`dfinenet sim` with the same settings), area-resized and normalised as the runtime does.
Prints and writes JSON with p50/p90/p99/max per configuration and per graph.

  python benches/ort/side_by_side.py --depth D.onnx --pose P.onnx --frames-dir SIM_DIR --json OUT
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch
from PIL import Image

# the runtime's resizing rules, as the training package implements them
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "train"))
from dfinenet_train.data import normalise_rgb, pose_input, resize_depth, resize_rgb  # noqa: E402


def load_inputs(frames_dir: Path, depth_path: str, pose_path: str, n: int):
    meta = {p.key: p.value for p in onnx.load(depth_path).metadata_props}
    H, W = int(meta["dfinenet.depth_height"]), int(meta["dfinenet.depth_width"])
    h, w = int(meta["dfinenet.pose_height"]), int(meta["dfinenet.pose_width"])
    scale = float(meta["dfinenet.input_scale"])
    out, prev = [], None
    for f in sorted((frames_dir / "rgb").glob("*.png"))[:n]:
        rgb01 = torch.from_numpy(resize_rgb(np.array(Image.open(f)), H, W))[None]
        sparse = np.asarray(Image.open(frames_dir / "sparse_paper" / f.name), np.float32) / 5000.0
        sp = resize_depth(sparse, H, W)[None, None] * np.float32(scale)
        frames = pose_input(rgb01, prev if prev is not None else rgb01, h, w)
        prev = rgb01
        out.append(({"rgb": normalise_rgb(rgb01).numpy(), "sparse": sp.astype(np.float32)}, {"frames": frames.numpy()}))
    return out


def session(path: str, threads: int) -> ort.InferenceSession:
    o = ort.SessionOptions()
    o.intra_op_num_threads = threads
    o.inter_op_num_threads = 1
    o.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    o.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(path, o, providers=["CPUExecutionProvider"])


def stats(ms: list[float]) -> dict:
    a = np.array(ms)
    return {"p50_ms": float(np.percentile(a, 50)), "p90_ms": float(np.percentile(a, 90)), "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()), "mean_ms": float(a.mean()), "frames": len(ms)}


def sequential(depth_path, pose_path, inputs, warmup, frames):
    d, p = session(depth_path, 2), session(pose_path, 2)
    total, td, tp = [], [], []
    for k in range(warmup + frames):
        di, pi = inputs[k % len(inputs)]
        t0 = time.perf_counter()
        d.run(None, di)
        t1 = time.perf_counter()
        p.run(None, pi)
        t2 = time.perf_counter()
        if k >= warmup:
            total.append((t2 - t0) * 1e3)
            td.append((t1 - t0) * 1e3)
            tp.append((t2 - t1) * 1e3)
    return {"frame": stats(total), "depth_graph": stats(td), "pose_graph": stats(tp)}


def concurrent(depth_path, pose_path, inputs, warmup, frames):
    d, p = session(depth_path, 1), session(pose_path, 1)
    start = [threading.Event(), threading.Event()]
    done = [threading.Event(), threading.Event()]
    job: list = [None]
    stop = [False]

    def worker(i, sess):
        while True:
            start[i].wait()
            start[i].clear()
            if stop[0]:
                return
            sess.run(None, job[0][i])
            done[i].set()

    threads = [threading.Thread(target=worker, args=(i, s), daemon=True) for i, s in enumerate((d, p))]
    for t in threads:
        t.start()
    total = []
    for k in range(warmup + frames):
        job[0] = inputs[k % len(inputs)]
        t0 = time.perf_counter()
        for e in start:
            e.set()
        for e in done:
            e.wait()
            e.clear()
        if k >= warmup:
            total.append((time.perf_counter() - t0) * 1e3)
    stop[0] = True
    for e in start:
        e.set()
    return {"frame": stats(total)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--depth", required=True)
    ap.add_argument("--pose", required=True)
    ap.add_argument("--frames-dir", required=True, type=Path)
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=30)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    inputs = load_inputs(a.frames_dir, a.depth, a.pose, 16)
    report = {
        "onnxruntime": ort.__version__,
        "inputs": f"{len(inputs)} frames of {a.frames_dir}",
        "sequential_2_threads": sequential(a.depth, a.pose, inputs, a.warmup, a.frames),
        "concurrent_2x1_thread": concurrent(a.depth, a.pose, inputs, a.warmup, a.frames),
    }
    for name in ("sequential_2_threads", "concurrent_2x1_thread"):
        f = report[name]["frame"]
        print(f"onnxruntime {name}: p50 {f['p50_ms']:.2f} ms  p99 {f['p99_ms']:.2f} ms  max {f['max_ms']:.2f} ms")
    if a.json:
        a.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
