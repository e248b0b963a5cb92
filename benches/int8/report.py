#!/usr/bin/env python3
"""Writes benches/report/int8.{md,json} from the figures scripts/int8-report.sh collected in
WORK: tract's and ONNX Runtime's graph times for f32 and both int8 forms, and the engine's
depth and pose accuracy on each form. The verdict: int8 is adopted only if, in tract, it is
faster than f32 on both graphs and its depth RMSE is at most 5 % above f32's everywhere.

  python benches/int8/report.py WORK OUT_DIR
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

FORMS = {"f32": "f32", "qdq": "int8 QDQ (convs)", "qop": "int8 QLinearConv", "qdq_all": "int8 QDQ (every op)"}
MAX_RMSE_COST = 0.05


def graph_ms(path: Path) -> dict[str, float]:
    """Median run time per graph ("depth", "pose") from a tract or ORT profile."""
    out = {}
    for g in json.loads(path.read_text()):
        name = g["graph"] if g["graph"] in ("depth", "pose") else Path(g["graph"]).stem
        out[name] = g["run_median_ms"]
    return out


def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def main() -> None:
    work, out_dir = Path(sys.argv[1]), Path(sys.argv[2])
    speed = {
        form: {
            "tract": graph_ms(work / f"tract_{form}.json"),
            "tract_avx2": graph_ms(work / f"tract_avx2_{form}.json"),
            "ort": graph_ms(work / f"ort_{form}.json"),
        }
        for form in FORMS
    }
    accuracy: dict[str, dict[str, dict]] = {form: {} for form in FORMS}
    for f in sorted(work.glob("eval_*.json")):
        form, seq, inp = f.stem.removeprefix("eval_").split("__")
        ours = json.loads(f.read_text())["ours"]
        accuracy[form][f"{seq} {inp}"] = {
            "depth_rmse_mm": ours["depth"]["rmse_mm"],
            "rpe_trans_mm": 1e3 * ours["pose"]["rpe_trans_rmse_m"],
            "rpe_rot_deg": ours["pose"]["rpe_rot_rmse_deg"],
        }
    cases = sorted(accuracy["f32"])
    costs = {
        form: {c: accuracy[form][c]["depth_rmse_mm"] / accuracy["f32"][c]["depth_rmse_mm"] - 1.0 for c in cases}
        for form in FORMS
        if form != "f32"
    }
    adopted = [
        form
        for form in costs
        if all(speed[form]["tract"][g] < speed["f32"]["tract"][g] for g in ("depth", "pose"))
        and max(costs[form].values()) <= MAX_RMSE_COST
    ]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    report = {
        "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M"),
        "commit": commit or "unknown",
        "machine": {"cpu_model": cpu_model(), "cores": os.cpu_count()},
        "speed_ms": speed,
        "accuracy": accuracy,
        "depth_rmse_cost": costs,
        "adopted": adopted,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "int8.json").write_text(json.dumps(report, indent=2) + "\n")

    m = report["machine"]
    lines = [
        "# int8 against f32: tract and ONNX Runtime, speed and accuracy",
        "",
        f"Written by `scripts/int8-report.sh` on {report['date_utc']} UTC from release binaries of commit "
        f"`{report['commit']}`. Machine: {m['cpu_model']}, {m['cores']} cores. Both shipped graphs quantised by "
        "ONNX Runtime's static quantiser (int8 weights per channel, uint8 activations, min/max calibration on 32 "
        "simulated training-distribution frames), the convolutions alone in its QDQ and operator forms, and every op it can "
        "in QDQ form (`benches/int8/quantize.py`). One sitting, idle machine.",
        "",
        "## Speed: median graph run, ms (one thread)",
        "",
        "tract: `op_profile` (the engine's optimised graph, fixed memory, 50 runs; AVX2+FMA-only: 20 runs). "
        "ONNX Runtime: `benches/ort/op_profile.py` (CPU provider, all graph optimisations, 50 runs).",
        "",
        "| graph | form | tract | tract ÷ f32 | tract AVX2+FMA only | ONNX Runtime | ORT ÷ f32 | tract ÷ ORT |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for g in ("depth", "pose"):
        for form, label in FORMS.items():
            s, f = speed[form], speed["f32"]
            lines.append(
                f"| {g} | {label} | {s['tract'][g]:.2f} | {s['tract'][g] / f['tract'][g]:.2f} | {s['tract_avx2'][g]:.2f} "
                f"| {s['ort'][g]:.2f} | {s['ort'][g] / f['ort'][g]:.2f} | {s['tract'][g] / s['ort'][g]:.2f} |"
            )
    lines += [
        "",
        "## Accuracy: the Rust engine on each form (`dfinenet run` + `dfinenet eval`)",
        "",
        "Depth RMSE (mm) and pose RPE per frame (translation mm / rotation °); in brackets the depth RMSE's change "
        "against f32. Simulated test split (room_900, corridor_900) and the real validation sequences; paper "
        "protocol (7 %, σ = 0.5·D) and clean 7 % input.",
        "",
        "| sequence, input | " + " | ".join(FORMS.values()) + " |",
        "|---|" + "---:|" * len(FORMS),
    ]
    for c in cases:
        cells = []
        for form in FORMS:
            a = accuracy[form][c]
            change = "" if form == "f32" else f" ({100 * costs[form][c]:+.1f} %)"
            cells.append(f"{a['depth_rmse_mm']:.1f}{change}; {a['rpe_trans_mm']:.2f} / {a['rpe_rot_deg']:.3f}")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    verdict = (
        f"**Adopted: {', '.join(FORMS[f] for f in adopted)}.**"
        if adopted
        else "**Not adopted: no int8 form is faster than f32 in tract on both graphs within a 5 % depth-RMSE cost; "
        "the engine ships f32.**"
    )
    lines += ["", "## Verdict", "", verdict, ""]
    (out_dir / "int8.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
