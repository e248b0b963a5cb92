#!/usr/bin/env python3
"""Summarises `dfinenet eval` JSON reports (scripts/model-card-eval.sh) as Markdown tables:
per input (paper protocol / clean), the mean over the indoor test sequences of each method's
depth metrics, then the out-of-domain street sequence, then pose (ours vs constant identity).
Standard library only."""

import json
import sys
from pathlib import Path
from statistics import mean

out = Path(sys.argv[1])
reports = {p.stem[len("eval_"):]: json.loads(p.read_text()) for p in sorted(out.glob("eval_*.json"))}


def rows(names, inp):
    table = {}
    for name in names:
        r = reports[f"{name}_{inp}"]
        methods = [("DFineNet-RT (ours)", r["ours"]["depth"])] + [(n, d) for n, d in r["baselines"]]
        for method, d in methods:
            table.setdefault(method, []).append(d)
    lines = ["| method | RMSE (mm) | MAE (mm) | iRMSE (1/km) | iMAE (1/km) |", "|---|---:|---:|---:|---:|"]
    for method, ds in table.items():
        m = {k: mean(d[k] for d in ds) for k in ("rmse_mm", "mae_mm", "irmse_per_km", "imae_per_km")}
        lines.append(f"| {method} | {m['rmse_mm']:.0f} | {m['mae_mm']:.0f} | {m['irmse_per_km']:.1f} | {m['imae_per_km']:.1f} |")
    return "\n".join(lines)


seqs = sorted({k.rsplit("_", 1)[0] for k in reports if not k.startswith("kitti")})
indoor = [s for s in seqs if not s.startswith("street")]
street = [s for s in seqs if s.startswith("street")]
labels = {"paper": "paper protocol (7 %, σ = 0.5·D)", "clean": "clean sparse input (7 %, no noise)"}
print(f"Indoor test sequences: {', '.join(indoor)} (60 frames each, 640×480, TUM fr1 intrinsics)\n")
for inp in ("paper", "clean"):
    print(f"**Depth, {labels[inp]}, mean over the indoor sequences**\n\n{rows(indoor, inp)}\n")
for inp in ("paper", "clean"):
    if street:
        print(f"**Depth, {labels[inp]}, street (out of the training domain)**\n\n{rows(street, inp)}\n")
print("**Pose (paper-protocol input), per sequence**\n")
print("| sequence | ATE ours (m) | ATE identity (m) | RPE trans ours (m) | RPE trans identity (m) | RPE rot ours (deg) | RPE rot identity (deg) |")
print("|---|---:|---:|---:|---:|---:|---:|")
for s in seqs:
    o = reports[f"{s}_paper"]["ours"]
    p, i = o["pose"], o["identity_pose"]
    print(f"| {s} | {p['ate_rmse_m']:.3f} | {i['ate_rmse_m']:.3f} | {p['rpe_trans_rmse_m']:.4f} | {i['rpe_trans_rmse_m']:.4f} | {p['rpe_rot_rmse_deg']:.3f} | {i['rpe_rot_rmse_deg']:.3f} |")
if "kitti_velodyne" in reports:
    print("\n**Depth, one real KITTI frame (2011_09_26 drive 0001 frame 5, its Velodyne scan as input; outdoor, out of the training domain)**\n")
    print(rows(["kitti"], "velodyne"))
