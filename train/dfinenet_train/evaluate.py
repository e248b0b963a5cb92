"""Evaluation CLI: a checkpoint on any TUM-layout folder, scored with design §7's metrics.

  python -m dfinenet_train.evaluate --checkpoint RUN/last.pt --data SEQ [--sensor paper] [--out DIR]

Runs the PyTorch model over the sequence (depth for every frame; pose chained T_world←cur
from consecutive pairs, as the runtime does), writes the predictions in `dfinenet run`'s
layout (depth/<t>.png at the sequence's resolution, depth.txt, trajectory.txt, run.json with
the sparse input used) and scores them with `dfinenet eval --baselines`: the metrics and the
classical baselines have one implementation, in Rust (eval/), used by the CLI, the demo and
the model card alike. The sparse input is corrupted on the fly by the named sensor model with
a seed, or read from the sequence's sparse_<name>/ folder with --sensor-folder.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image
from scipy.spatial.transform import Rotation

from . import pass_through, sensors
from .data import TumSequence, pose_input, resize_depth, resize_rgb
from .geometry import pose_vec_to_matrix
from .train import load_model


def _tum_line(t: float, m: np.ndarray) -> str:
    q = Rotation.from_matrix(m[:3, :3]).as_quat()
    if q[3] < 0:
        q = -q
    x, y, z = m[:3, 3]
    return f"{t:.6f} {x:.9f} {y:.9f} {z:.9f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}"


def predict(model, seq: TumSequence, out: Path, sensor: str | None, sensor_folder: str | None, seed: int, frames: int | None = None) -> None:
    model.eval()
    (h, w), (ph, pw) = model.depth_size, model.pose_size
    sw, sh = seq.size
    (out / "depth").mkdir(parents=True, exist_ok=True)
    depth_list = ["# depth maps predicted by dfinenet_train.evaluate", "# timestamp filename"]
    traj = ["# dfinenet_train.evaluate: T_world<-cam, world = first camera", "# timestamp tx ty tz qx qy qz qw"]
    world = np.eye(4)
    prev = None
    n = min(frames or len(seq), len(seq))
    for i in range(n):
        rgb = seq.read_rgb(i)
        gt = seq.read_depth(i)
        if sensor_folder:
            sparse = seq.read_sensor(sensor_folder, i)
        else:
            sparse = sensors.apply(sensor or "paper", gt, seq.k, np.random.default_rng([seed, i]))
        rgb01 = torch.from_numpy(resize_rgb(rgb, h, w))[None]
        sp = torch.from_numpy(resize_depth(sparse, h, w))[None, None]
        with torch.no_grad():
            d = model.depth(rgb01, sp)
            if prev is not None:
                model.pose_net.export_pose_only = True
                vec = model.pose_net(pose_input(rgb01, prev, ph, pw))
                model.pose_net.export_pose_only = False
                world = world @ pose_vec_to_matrix(vec.double())[0].numpy()
            # as the runtime: bilinear to the sensor's size, then the sample pass-through
            d_sensor = F.interpolate(d, size=(sh, sw), mode="bilinear", align_corners=False)[0, 0].numpy() if (sh, sw) != (h, w) else d[0, 0].numpy()
            d_sensor = pass_through.apply(d_sensor, sparse, rgb)[0]
        prev = rgb01
        t = seq.timestamps[i]
        name = f"{t:.6f}.png"
        Image.fromarray(np.clip(np.round(d_sensor * seq.depth_factor), 1, 65535).astype(np.uint16)).save(out / "depth" / name)
        depth_list.append(f"{t:.6f} depth/{name}")
        traj.append(_tum_line(t, world))
    (out / "depth.txt").write_text("\n".join(depth_list) + "\n")
    (out / "trajectory.txt").write_text("\n".join(traj) + "\n")
    sparse_input = {"kind": "folder", "sensor": sensor_folder} if sensor_folder else {"kind": "corrupt", "model": sensor or "paper", "seed": seed}
    (out / "run.json").write_text(json.dumps({"sparse_input": sparse_input, "frames": n, "depth_factor": seq.depth_factor, "producer": "dfinenet_train.evaluate"}, indent=2) + "\n")


def find_dfinenet(profiles: tuple[str, ...] = ("release", "debug")) -> Path:
    """The `dfinenet` binary in the shared cargo target directory, first profile found."""
    import os

    target = Path(os.environ.get("CARGO_TARGET_DIR", "/var/tmp/dfinenet-target"))
    for profile in profiles:
        if (target / profile / "dfinenet").exists():
            return target / profile / "dfinenet"
    raise FileNotFoundError(f"no dfinenet binary under {target}; run `cargo build --workspace --all-targets` first")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m dfinenet_train.evaluate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--data", required=True, help="TUM-layout folder with ground truth")
    ap.add_argument("--out", default=None, help="prediction folder (default: <checkpoint dir>/eval_<sequence>)")
    ap.add_argument("--sensor", default="paper", help="on-the-fly sensor model (paper, clean, lidar16/32/64, mix)")
    ap.add_argument("--sensor-folder", default=None, help="use the sequence's sparse_<NAME>/ instead")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--no-baselines", action="store_true")
    ap.add_argument("--dfinenet", default=None, help="path of the dfinenet binary")
    a = ap.parse_args(argv)
    model, _ = load_model(a.checkpoint)
    seq = TumSequence.open(a.data)
    out = Path(a.out or Path(a.checkpoint).parent / f"eval_{seq.root.name}")
    predict(model, seq, out, a.sensor, a.sensor_folder, a.seed, a.frames)
    try:
        binary = a.dfinenet or str(find_dfinenet())
    except FileNotFoundError as e:
        sys.exit(str(e))
    cmd = [binary, "eval", "--gt", str(seq.root), "--pred", str(out), "--json", str(out / "eval.json")]
    if a.frames:
        cmd += ["--frames", str(a.frames)]
    if not a.no_baselines:
        cmd.append("--baselines")
    # the baselines must see the same samples: pass the folder; on-the-fly corruption in
    # Python and Rust use different generators, so the Rust side draws its own with the seed
    if a.sensor_folder:
        cmd += ["--sensor", a.sensor_folder]
    elif a.sensor in ("paper", "clean", "lidar16", "lidar32", "lidar64"):
        cmd += ["--corrupt", a.sensor, "--seed", str(a.seed)]
    subprocess.run(cmd, check=True)


if __name__ == "__main__":
    main()
