#!/usr/bin/env python3
"""Merges one benchmark run (scripts/bench-report.sh) into benches/report/NAME.{json,md} (NAME
the optional third argument, default `latest`):
our latency binary (Rust API flat and at camera rate, C API flat; fixed memory, and the Rust
API flat once more on the system allocator), the shared-memory transport overhead, against ONNX Runtime on the
same graphs and frames, the ours/ORT ratios for p50 and p99, and achieved GFLOP/s against
this CPU's peak."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from onnx_flops import cpu_peak_gflops, graph_flops  # noqa: E402

run_dir, out_dir = Path(sys.argv[1]), Path(sys.argv[2])
report_name = sys.argv[3] if len(sys.argv) > 3 else "latest"
ours = {k: json.loads((run_dir / f"latency_{k}.json").read_text()) for k in ("rust_flat", "rust_camera", "c_flat", "rust_flat_system", "rust_flat_avx2")}
op_profile = json.loads((run_dir / "op_profile.json").read_text())
ort_op_profile = json.loads((run_dir / "ort_op_profile.json").read_text())
ort = json.loads((run_dir / "ort.json").read_text())
transport = json.loads((run_dir / "transport.json").read_text())
depth, pose = ours["rust_flat"]["depth_model"], ours["rust_flat"]["pose_model"]
flops = {"depth": graph_flops(depth), "pose": graph_flops(pose)}
gflop = (flops["depth"] + flops["pose"]) / 1e9
peak = cpu_peak_gflops()
seq, conc = ort["sequential_2_threads"]["frame"], ort["concurrent_2x1_thread"]["frame"]
best = min((seq, conc), key=lambda f: f["p50_ms"])
rf = ours["rust_flat"]
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip() or "unknown"


def locked_version(crate: str) -> str:
    """The version of `crate` in the workspace's Cargo.lock (what the binaries were built with)."""
    lock = tomllib.loads((Path(__file__).resolve().parents[2] / "Cargo.lock").read_text())
    return next((p["version"] for p in lock["package"] if p["name"] == crate), "unknown")


tract_version = locked_version("tract-core")
report = {
    "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
    "commit": commit,
    "machine": rf["machine"],
    "peak": peak,
    "graphs": {"depth": depth, "pose": pose, "gflop_per_frame": {"depth": flops["depth"] / 1e9, "pose": flops["pose"] / 1e9}},
    "ours": ours,
    "op_profile": {"tract": op_profile, "onnxruntime": ort_op_profile},
    "transport": transport,
    "onnxruntime": ort,
    "ratios_ours_over_ort": {
        "whole_frame_vs_ort_sequential": {"p50": rf["p50_ms"] / seq["p50_ms"], "p99": rf["p99_ms"] / seq["p99_ms"]},
        "whole_frame_vs_ort_concurrent": {"p50": rf["p50_ms"] / conc["p50_ms"], "p99": rf["p99_ms"] / conc["p99_ms"]},
        "graphs_only_vs_ort_best": {"p50": rf["graphs_p50_ms"] / best["p50_ms"], "p99": rf["graphs_p99_ms"] / best["p99_ms"]},
    },
    "gflops_achieved": {
        "ours_graphs_p50": gflop / (rf["graphs_p50_ms"] / 1e3),
        "ort_sequential_p50": gflop / (seq["p50_ms"] / 1e3),
        "ort_concurrent_p50": gflop / (conc["p50_ms"] / 1e3),
    },
}
out_dir.mkdir(parents=True, exist_ok=True)
(out_dir / f"{report_name}.json").write_text(json.dumps(report, indent=2) + "\n")

m = rf["machine"]
lines = [
    "# Benchmark report",
    "",
    f"Written by `scripts/bench-report.sh` on {report['date_utc']} UTC from release binaries of commit `{commit}`. Machine: {m['cpu_model']}, {m['cores']} cores, "
    f"{' '.join(m['simd_flags'])}, kernel {m['kernel']}. Graphs: `{Path(depth).parent.name}/` "
    f"({report['graphs']['gflop_per_frame']['depth']:.2f} GFLOP depth + {report['graphs']['gflop_per_frame']['pose']:.2f} GFLOP pose per frame). "
    f"Frames: 640×480 simulated room (seed 77, paper sensor), {rf['warmup_frames']} warm-up, then {len(rf['runs'])} runs of {rf['frames']} measured frames per line "
    "(one engine per line, warmed up once).",
    "",
    "## Latency against the budget (every run's p99 ≤ {:.1f} ms: the {:.0f} ms budget less 20 % headroom)".format(rf["pass_p99_ms"], rf["budget_p99_ms"]),
    "",
    "p50 is the median over the runs; p99, p99.9 and max are the worst run's. A line passes only if every run passes.",
    "",
    "| line | p50 (ms) | p90 | worst p99 | worst p99.9 | worst max | jitter σ | CPU ms/frame | peak RSS (MiB) | runs passed | verdict |",
    "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
]
names = {"rust_flat": "Rust flat", "rust_camera": "Rust 30 Hz", "c_flat": "C flat", "rust_flat_system": "Rust flat, system allocator", "rust_flat_avx2": "Rust flat, tract AVX2+FMA only"}
for name, r in ours.items():
    passed = sum(x["verdict"] == "PASS" for x in r["runs"])
    lines.append(f"| {names[name]} | {r['p50_ms']:.2f} | {r['p90_ms']:.2f} | {r['p99_ms']:.2f} | {r['p999_ms']:.2f} | {r['max_ms']:.2f} | {r['jitter_std_ms']:.2f} | {r['cpu_ms_per_frame']:.1f} | {r['peak_rss_mib']:.0f} | {passed}/{len(r['runs'])} | {r['verdict']} |")
lines += ["", "Each run (p50 / p99 / p99.9 / max, ms):", "", "| line | " + " | ".join(f"run {i + 1}" for i in range(len(rf["runs"]))) + " |", "|---|" + "---:|" * len(rf["runs"])]
for name, r in ours.items():
    lines.append(f"| {names[name]} | " + " | ".join(f"{x['p50_ms']:.1f} / {x['p99_ms']:.1f} / {x['p999_ms']:.1f} / {x['max_ms']:.1f}" for x in r["runs"]) + " |")
lines += [
    "",
    "## Where the tail comes from (Rust API, flat, each run)",
    "",
    "For the frames above each run's p99 and for all frames: how often the depth worker, the pose worker or the calling "
    "thread was preempted (an involuntary context switch during its part of the frame), any of them took a page fault, or "
    "one ended on another CPU than it started on (`getrusage(RUSAGE_THREAD)` and `sched_getcpu` around each graph run and "
    "each `Engine::process`; `FrameResult::threads`).",
    "",
    "| run | frames > p99 | depth preempted | pose preempted | caller preempted | page fault | migrated | (all frames: depth / pose / caller preempted) |",
    "|---|---:|---:|---:|---:|---:|---:|---|",
]
for i, x in enumerate(rf["runs"]):
    t = x.get("tail")
    if t:
        sl, al = t["slow"], t["all"]
        pc = lambda v: f"{100 * v:.0f} %"
        lines.append(f"| {i + 1} | {t['slow_frames']} | {pc(sl['depth_preempted'])} | {pc(sl['pose_preempted'])} | {pc(sl['caller_preempted'])} | {pc(sl['any_page_fault'])} | {pc(sl['any_migrated'])} | {pc(al['depth_preempted'])} / {pc(al['pose_preempted'])} / {pc(al['caller_preempted'])} |")


def op_table(title: str, g: dict) -> list[str]:
    out = ["", f"### {title}: {g['run_median_ms']:.2f} ms per run (median of {g['runs']}), nodes sum to {g['node_total_ms']:.2f} ms", "", "| op | nodes | ms | share |", "|---|---:|---:|---:|"]
    out += [f"| {o['op']} | {o['nodes']} | {o['ms']:.2f} | {100 * o['share']:.0f} % |" for o in g["by_op"]]
    return out


lines += ["", "## Per-op profile, one thread (tract: `op_profile`; ONNX Runtime: its own profiler, `benches/ort/op_profile.py`)", ""]
lines.append("Same graphs, deterministic inputs of the contract's shapes, one thread pinned to core 0 (tract) or one intra-op thread (ORT); medians over 100 runs after 20.")
for t, o in zip(op_profile, ort_op_profile):
    lines += op_table(f"tract, {t['graph']} graph", t)
    slow = sorted(t["nodes"], key=lambda n: -n["median_ms"])[:8]
    lines += ["", "slowest tract nodes:", "", "| node | op | output | ms |", "|---|---|---|---:|"]
    lines += [f"| `{n['name']}` | {n['op']} | {n['output_shape']} | {n['median_ms']:.3f} |" for n in slow]
    lines += ["", "shape rules: " + ("; ".join(t["warnings"]) if t["warnings"] else "no generic Resize, no high-resolution 1-channel convolution")]
    lines += op_table(f"ONNX Runtime, {Path(o['graph']).name}", o)
fx, sy = ours["rust_flat"], ours["rust_flat_system"]
lines += [
    "",
    "## Fixed memory against the system allocator (Rust API, flat)",
    "",
    f"Fixed memory: {fx['fixed_memory_reserved_bytes'] / 2**20:.0f} MiB arena reserved at init, "
    f"{fx['fixed_memory_high_water_bytes'] / 2**20:.2f} MiB carved (high-water) by the warm-up; 0 system-allocator calls per frame "
    "(`alloc_census --memory fixed`, tests `fixed_memory_*`). System: glibc malloc serves tract's per-op tensors.",
    "",
    "| memory | p50 (ms) | p99 | p99.9 | max | jitter σ | p99 − p50 | CPU ms/frame | peak RSS (MiB) |",
    "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
]
for name, r in (("fixed (default)", fx), ("system allocator", sy)):
    lines.append(f"| {name} | {r['p50_ms']:.2f} | {r['p99_ms']:.2f} | {r['p999_ms']:.2f} | {r['max_ms']:.2f} | {r['jitter_std_ms']:.2f} | {r['jitter_p99_minus_p50_ms']:.2f} | {r['cpu_ms_per_frame']:.1f} | {r['peak_rss_mib']:.0f} |")
lines += [
    "",
    "## Shared-memory transport (dfinenet-service loop and client over iceoryx2)",
    "",
    "`transport` bench: the service loop (`Server::serve`, what `dfinenet-service` runs) on one thread, the client on "
    "another; each recorded 640×480 frame is written into a loaned slot (not timed), then publish → result in hand is "
    "timed. Overhead = that round trip minus the engine's own time for the frame (`timings.total_us` of the result): "
    "header checks, loans, send, notify, wake-ups, receive on both sides. "
    f"{len(transport['runs'])} runs of {transport['frames']} frames after {transport['warmup_frames']} warm-up; the table is over all runs.",
    "",
    "| | p50 (ms) | p99 | p99.9 | max | mean |",
    "|---|---:|---:|---:|---:|---:|",
]
for name in ("round_trip", "engine", "overhead"):
    q = transport[name]
    lines.append(f"| {name.replace('_', ' ')} | {q['p50_ms']:.3f} | {q['p99_ms']:.3f} | {q['p999_ms']:.3f} | {q['max_ms']:.3f} | {q['mean_ms']:.3f} |")
lines += [
    "",
    "Each run (round trip p99 / overhead p99, ms): " + ", ".join(f"{r['round_trip_p99_ms']:.2f} / {r['overhead_p99_ms']:.3f} ({r['verdict']})" for r in transport["runs"]) + ".",
    "",
    f"Verdict: in every run, overhead p99 ≤ {transport['budget_overhead_p99_ms']:.2f} ms and round trip (what a client of the service sees) p99 ≤ {transport['pass_round_trip_p99_ms']:.1f} ms: **{transport['verdict']}**.",
    "",
    f"## Side by side with ONNX Runtime {ort['onnxruntime']} (CPU provider, same graphs, same frames, same invocation)",
    "",
    "| run | p50 (ms) | p99 (ms) | max (ms) | what is timed |",
    "|---|---:|---:|---:|---|",
    f"| ours, Rust API, whole frame | {rf['p50_ms']:.2f} | {rf['p99_ms']:.2f} | {rf['max_ms']:.2f} | resize 640×480 → model inputs, both graphs concurrently, output copy |",
    f"| ours, inside the graphs | {rf['graphs_p50_ms']:.2f} | {rf['graphs_p99_ms']:.2f} | – | whole frame minus our pre/postprocessing |",
    *([f"| ours, pose refinement | {rf['pose_refine_p50_ms']:.2f} | {rf['pose_refine_p99_ms']:.2f} | – | direct alignment on the calling thread while the depth graph runs, inside the line above (ORT has none) |"] if rf.get("pose_refine_p50_ms") is not None else []),
    *([f"| ours, our own stages | {rf['stages_p50_ms']:.2f} | {rf['stages_p99_ms']:.2f} | – | checks, resampling and normalisation of the inputs, depth copy out, pose chaining |"] if rf.get("stages_p50_ms") is not None else []),
    f"| ORT sequential, 2 intra-op threads | {seq['p50_ms']:.2f} | {seq['p99_ms']:.2f} | {seq['max_ms']:.2f} | depth then pose, model-resolution inputs prepared beforehand |",
    f"| ORT concurrent, 2 sessions × 1 thread | {conc['p50_ms']:.2f} | {conc['p99_ms']:.2f} | {conc['max_ms']:.2f} | both graphs at once on two threads |",
    "",
    "| ratio ours / ORT | p50 | p99 |",
    "|---|---:|---:|",
]
for k, v in report["ratios_ours_over_ort"].items():
    lines.append(f"| {k.replace('_', ' ')} | {v['p50']:.2f} | {v['p99']:.2f} |")
g = report["gflops_achieved"]
lines += [
    "",
    "## Achieved GFLOP/s against peak",
    "",
    f"Peak: {peak['cores']} cores × {peak['simd_lanes_f32']} f32 lanes × {peak['fma_units']} FMA/cycle × 2 × {peak['clock_ghz']:.2f} GHz = **{peak['peak_gflops']:.0f} GFLOP/s** ({peak['assumption']}). "
    f"FLOPs: convolutions only, 2 per multiply-add ({gflop:.2f} GFLOP per frame).",
    "",
    "| engine | GFLOP/s at p50 | % of peak |",
    "|---|---:|---:|",
    f"| ours (tract {tract_version}), graphs only | {g['ours_graphs_p50']:.1f} | {100 * g['ours_graphs_p50'] / peak['peak_gflops']:.0f} % |",
    f"| ORT sequential | {g['ort_sequential_p50']:.1f} | {100 * g['ort_sequential_p50'] / peak['peak_gflops']:.0f} % |",
    f"| ORT concurrent | {g['ort_concurrent_p50']:.1f} | {100 * g['ort_concurrent_p50'] / peak['peak_gflops']:.0f} % |",
    "",
]
(out_dir / f"{report_name}.md").write_text("\n".join(lines))
print("\n".join(lines))
