#!/usr/bin/env python3
"""Summarises `dfinenet eval` JSON reports (scripts/model-card-eval.sh) as Markdown tables,
with the depth targets of the model card checked and printed as PASS/FAIL:

- real validation sequences (never trained on), paper protocol: RMSE ≤ 0.7 × the kNN median
  of the same samples; clean 7 %: RMSE ≤ nearest fill and ≤ IP-Basic;
- the synthetic indoor test split, per sensor: ours against the best classical baseline;
- the real KITTI frame with its LiDAR scan: RMSE ≤ IP-Basic.

Then pose: ours against identity and the constant-velocity priors, with the pose targets
checked per sequence. Standard library only.

  python3 scripts/model_card_table.py OUT_DIR
"""

import json
import sys
from pathlib import Path
from statistics import mean

OURS = "DFineNet-RT (ours)"
KNN, NEAREST, IP_BASIC = "kNN median (k=5)", "nearest fill", "IP-Basic"
METRICS = ("rmse_mm", "mae_mm", "irmse_per_km", "imae_per_km")
LABELS = {
    "paper": "paper protocol (7 %, σ = 0.5·D)",
    "clean": "clean 7 % (no noise)",
    "lidar16": "16-beam LiDAR",
    "lidar32": "32-beam LiDAR",
    "lidar64": "64-beam LiDAR",
    "stereo": "stereo (holes at low texture)",
    "tof": "ToF (dense, ≤ 5 m)",
    "vio": "400 VIO points (5 % noise)",
    "velodyne": "its Velodyne scan",
}

out = Path(sys.argv[1])
reports = {p.stem[len("eval_") :]: json.loads(p.read_text()) for p in sorted(out.glob("eval_*.json"))}
verdicts: list[tuple[str, bool]] = []


def methods(names: list[str], inp: str) -> dict[str, dict[str, float]]:
    """Each method's metrics, averaged over the sequences `names` with input `inp`."""
    table: dict[str, list[dict]] = {}
    for name in names:
        r = reports[f"{name}_{inp}"]
        for method, d in [(OURS, r["ours"]["depth"])] + [(n, d) for n, d in r["baselines"]]:
            table.setdefault(method, []).append(d)
    return {m: {k: mean(d[k] for d in ds) for k in METRICS} | {"images": sum(d["images"] for d in ds), "edge_f1": edge_f1(ds)} for m, ds in table.items()}


def edge_f1(ds: list[dict]) -> float | None:
    """Mean depth-boundary F1 over the reports that have one (design §7; older reports and
    ground truth without boundaries have none)."""
    f1 = [d["boundary_f1"] for d in ds if d.get("boundary_f1") is not None]
    return mean(f1) if f1 else None


def f1_text(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"


def table(ms: dict[str, dict[str, float]]) -> str:
    lines = ["| method | RMSE (mm) | MAE (mm) | iRMSE (1/km) | iMAE (1/km) | edge F1 |", "|---|---:|---:|---:|---:|---:|"]
    for method, m in ms.items():
        lines.append(f"| {method} | {m['rmse_mm']:.0f} | {m['mae_mm']:.0f} | {m['irmse_per_km']:.1f} | {m['imae_per_km']:.1f} | {f1_text(m['edge_f1'])} |")
    return "\n".join(lines)


def check(what: str, ok: bool) -> str:
    verdicts.append((what, ok))
    return f"{'PASS' if ok else 'FAIL'}: {what}"


inputs_of = lambda name: sorted(k[len(name) + 1 :] for k in reports if k.startswith(name + "_"))  # noqa: E731
names = sorted({k.rsplit("_", 1)[0] for k in reports})
real = [n for n in names if n.startswith("real_")]
sim = [n for n in names if not n.startswith(("real_", "kitti"))]
indoor = [s for s in sim if not s.startswith("street")]
street = [s for s in sim if s.startswith("street")]

for name in real:
    print(f"### Real validation: {name[len('real_'):]} (never trained on)\n")
    for inp in inputs_of(name):
        ms = methods([name], inp)
        ours = ms[OURS]["rmse_mm"]
        print(f"**{LABELS.get(inp, inp)}**, {ms[OURS]['images']:.0f} frames\n\n{table(ms)}\n")
        if inp == "paper":
            print(check(f"{name} paper: RMSE {ours:.0f} mm ≤ 0.7 × kNN median {ms[KNN]['rmse_mm']:.0f} mm", ours <= 0.7 * ms[KNN]["rmse_mm"]) + "\n")
        if inp == "clean":
            best = min(ms[NEAREST]["rmse_mm"], ms[IP_BASIC]["rmse_mm"])
            print(check(f"{name} clean: RMSE {ours:.0f} mm ≤ nearest fill {ms[NEAREST]['rmse_mm']:.0f} and IP-Basic {ms[IP_BASIC]['rmse_mm']:.0f} mm", ours <= best) + "\n")

print(f"### Synthetic test split: {', '.join(indoor)} (640×480, TUM fr1 intrinsics)\n")
print("**Depth per sensor, mean over the indoor test sequences: ours against the best classical baseline**\n")
print("| sensor | frames | ours RMSE (mm) | best classical | its RMSE (mm) | ours / best | | ours edge F1 | best classical edge F1 |")
print("|---|---:|---:|---|---:|---:|---|---:|---:|")
for inp in LABELS:
    if not all(f"{s}_{inp}" in reports for s in indoor) or not indoor:
        continue
    ms = methods(indoor, inp)
    ours = ms[OURS]["rmse_mm"]
    best = min((m for m in ms if m != OURS), key=lambda m: ms[m]["rmse_mm"])
    ok = ours <= ms[best]["rmse_mm"]
    verdicts.append((f"synthetic {inp}: ours {ours:.0f} mm vs {best} {ms[best]['rmse_mm']:.0f} mm", ok))
    best_f1 = max((ms[m]["edge_f1"] for m in ms if m != OURS and ms[m]["edge_f1"] is not None), default=None)
    print(f"| {LABELS[inp]} | {ms[OURS]['images']:.0f} | {ours:.0f} | {best} | {ms[best]['rmse_mm']:.0f} | {ours / ms[best]['rmse_mm']:.2f} | {'PASS' if ok else 'FAIL'} | {f1_text(ms[OURS]['edge_f1'])} | {f1_text(best_f1)} |")
print()
for inp in ("paper", "clean"):
    if indoor and all(f"{s}_{inp}" in reports for s in indoor):
        print(f"**Depth, {LABELS[inp]}, mean over the indoor test sequences**\n\n{table(methods(indoor, inp))}\n")
    if street and f"{street[0]}_{inp}" in reports:
        print(f"**Depth, {LABELS[inp]}, street (out of the training domain)**\n\n{table(methods(street, inp))}\n")

if "kittival_velodyne" in reports:
    ms = methods(["kittival"], "velodyne")
    print("**Depth, two real KITTI frames held out for validation (`kitti_zsdc_validation`, their Velodyne scans as input; chosen on, so not a test)**\n")
    print(table(ms) + "\n")

if "kitti_velodyne" in reports:
    ms = methods(["kitti"], "velodyne")
    print("**Depth, one real KITTI frame (2011_09_26 drive 0001 frame 5, its Velodyne scan as input; outdoor, out of the training domain)**\n")
    print(table(ms) + "\n")
    print(check(f"KITTI frame: RMSE {ms[OURS]['rmse_mm']:.0f} mm ≤ IP-Basic {ms[IP_BASIC]['rmse_mm']:.0f} mm", ms[OURS]["rmse_mm"] <= ms[IP_BASIC]["rmse_mm"]) + "\n")

# Pose: the longer pose-only runs of the script (pose_<sequence>.json) where there are some,
# else the depth runs' first frames.
pose_reports = {p.stem[len("pose_") :]: json.loads(p.read_text()) for p in sorted(out.glob("pose_*.json"))}
pose_reports = {s: pose_reports.get(s) or reports[f"{s}_paper"] for s in real + sim if s in pose_reports or f"{s}_paper" in reports}
pose_runs = {s: r["ours"] for s, r in pose_reports.items()}
KINDS = ("pose", "identity_pose", "constant_velocity_pose", "constant_velocity_truth_pose")


def _positions(path: Path) -> list[tuple[float, list[float]]]:
    rows = (line.split() for line in path.read_text().splitlines() if line.strip() and not line.startswith("#"))
    return sorted((float(r[0]), [float(v) for v in r[1:4]]) for r in rows)


def truth_jitter_floor_mm(report: dict) -> float | None:
    """The frame-to-frame RPE (translation, mm) that noise in the ground truth alone gives.

    Ground truth from a tracker (7-Scenes: KinectFusion) jitters from pose to pose; a perfect
    estimate is then scored with that jitter. Per axis, the second difference of the true
    positions at the run's frame times is acceleration plus jitter j_{k+1} − 2j_k + j_{k−1}:
    white jitter of variance σ² adds 6σ² to its variance and −4σ² to its lag-1 covariance,
    while an acceleration that changes smoothly from frame to frame adds about as much to
    both; so σ² ≈ (variance − lag-1 covariance) / 10, and the RPE of a perfect estimate is
    √2·σ summed over the axes. An upper estimate: motion that is not smooth counts as jitter.
    """
    try:
        truth = _positions(Path(report["gt"]) / "groundtruth.txt")
        times = [t for t, _ in _positions(Path(report["pred"]) / "trajectory.txt")]
    except (KeyError, OSError, ValueError, IndexError):
        return None
    ts = [t for t, _ in truth]
    at = []
    for t in times:  # linear interpolation, as TUM ground truth runs at its own rate
        i = min(max(1, next((k for k in range(len(ts)) if ts[k] >= t), len(ts) - 1)), len(ts) - 1)
        (t0, p0), (t1, p1) = truth[i - 1], truth[i]
        w = 0.0 if t1 == t0 else min(max((t - t0) / (t1 - t0), 0.0), 1.0)
        at.append([a + w * (b - a) for a, b in zip(p0, p1)])
    if len(at) < 5:
        return None
    # velocity differences times the mean interval: the second difference, also where frame
    # times are uneven (TUM's are)
    step = (times[-1] - times[0]) / (len(times) - 1)
    sigma2 = 0.0
    for axis in range(3):
        v = [(b[axis] - a[axis]) / max(t1 - t0, 1e-9) for a, b, t0, t1 in zip(at, at[1:], times, times[1:])]
        d = [(b - a) * step for a, b in zip(v, v[1:])]
        m = mean(d)
        var = mean((v - m) ** 2 for v in d)
        cov1 = mean((a - m) * (b - m) for a, b in zip(d, d[1:]))
        sigma2 += max(var - cov1, 0.0) / 10
    return (2 * sigma2) ** 0.5 * 1000


def cells(runs: list[dict], key: str, scale: float, fmt: str) -> str:
    return " / ".join(format(r[key] * scale, fmt) if r.get(key) is not None else "–" for r in runs)


print("**Pose (paper-protocol input), per sequence: ours / identity / constant velocity from our own past (CV own, causal) / constant velocity from the true past (CV true)**\n")
print("| sequence | frames | RPE trans (mm) | RPE rot (deg) | path scale (ours) | truth's own jitter (mm) | targets |")
print("|---|---:|---|---|---:|---:|---|")
pose_verdicts = []
for s, o in pose_runs.items():
    runs = [o.get(k) or {} for k in KINDS]
    ours, ident, cv = runs[0], runs[1], runs[2]
    checks = {
        "trans ≤ 0.5×identity": ours["rpe_trans_rmse_m"] <= 0.5 * ident["rpe_trans_rmse_m"],
        "rot ≤ 0.5×identity": ours["rpe_rot_rmse_deg"] <= 0.5 * ident["rpe_rot_rmse_deg"],
        "trans < CV own": bool(cv) and ours["rpe_trans_rmse_m"] < cv["rpe_trans_rmse_m"],
        "rot < CV own": bool(cv) and ours["rpe_rot_rmse_deg"] < cv["rpe_rot_rmse_deg"],
        "scale ±10 %": abs(ours.get("path_scale", 0.0) - 1.0) <= 0.1,
    }
    failed = [k for k, ok in checks.items() if not ok]
    pose_verdicts.append((s, not failed))
    verdict = "PASS" if not failed else "FAIL: " + ", ".join(failed)
    floor = truth_jitter_floor_mm(pose_reports[s])
    print(f"| {s} | {ours['poses']} | {cells(runs, 'rpe_trans_rmse_m', 1000, '.1f')} | {cells(runs, 'rpe_rot_rmse_deg', 1, '.3f')} | {ours.get('path_scale', 0.0):.2f} | {'–' if floor is None else format(floor, '.1f')} | {verdict} |")
if pose_verdicts:
    print("\n(*truth's own jitter*: the translation RPE a perfect estimate would score against this ground truth, estimated from its second differences — `truth_jitter_floor_mm` in scripts/model_card_table.py; an upper estimate.)\n")
    print(f"\n**Pose targets: {sum(ok for _, ok in pose_verdicts)} of {len(pose_verdicts)} sequences PASS** (RPE translation and rotation ≤ 0.5 × identity and below CV own, path scale within 10 %)\n")
    print("**Pose over longer spans, same runs: ours / identity / CV own / CV true** (ATE after a rigid and after a similarity alignment; RPE over 1 s, – where a run is shorter)\n")
    print("| sequence | ATE (m) | ATE sim(3) (m) | RPE 1 s trans (mm) | RPE 1 s rot (deg) |")
    print("|---|---|---|---|---|")
    for s, o in pose_runs.items():
        runs = [o.get(k) or {} for k in KINDS]
        print(f"| {s} | {cells(runs, 'ate_rmse_m', 1, '.3f')} | {cells(runs, 'ate_scaled_rmse_m', 1, '.3f')} | {cells(runs, 'rpe_1s_trans_rmse_m', 1000, '.0f')} | {cells(runs, 'rpe_1s_rot_rmse_deg', 1, '.2f')} |")

# Pose with accurate samples (clean 7 %): the refinement's depth term runs (docs/design.md §3,
# "Pose refinement"); not a target, the issue's are under the paper protocol above.
clean_runs = {p.stem[len("poseclean_") :]: json.loads(p.read_text())["ours"] for p in sorted(out.glob("poseclean_*.json"))}
if clean_runs:
    print("\n**Pose with accurate samples (clean 7 %: the refinement's depth term runs), same sequences: ours / identity / CV own / CV true** (not a target: those are under the paper protocol above)\n")
    print("| sequence | frames | RPE trans (mm) | RPE rot (deg) | path scale (ours) | ATE sim(3) (m) |")
    print("|---|---:|---|---|---:|---|")
    for s, o in clean_runs.items():
        runs = [o.get(k) or {} for k in KINDS]
        print(f"| {s} | {runs[0]['poses']} | {cells(runs, 'rpe_trans_rmse_m', 1000, '.1f')} | {cells(runs, 'rpe_rot_rmse_deg', 1, '.3f')} | {runs[0].get('path_scale', 0.0):.2f} | {cells(runs, 'ate_scaled_rmse_m', 1, '.3f')} |")

passed = sum(ok for _, ok in verdicts)
print(f"\n**Depth targets: {passed} of {len(verdicts)} PASS**" + "".join(f"\n- {'PASS' if ok else 'FAIL'}: {w}" for w, ok in verdicts))
