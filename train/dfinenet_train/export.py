"""Export CLI: a checkpoint → the two ONNX graphs of the model contract (design §4).

  python -m dfinenet_train.export --checkpoint RUN/last.pt [RUN/step_N.pt ...] --out models/NAME \
      [--reference-sequence SEQ] [--training-data "text"]

Several checkpoints of one run are exported as one model with their weights averaged.

Writes NAME/depth.onnx and NAME/pose.onnx (opset 17, fixed shapes, BatchNorm folded into the
convolutions, the explainability-mask decoder left out: the runtime needs only the pose),
both carrying the contract metadata. With --reference-sequence it also writes
NAME/reference/: two consecutive frames of that sequence at the model resolution (raw RGB8
and u16 sparse depth, TUM factor 5000) and PyTorch's outputs for them, in the fixture
manifest format the Rust tests read, so the runtime is checked against PyTorch (< 1e-4); and
one sparse map at the sequence's sensor resolution with training's reduction of it, so the
runtime's reduction is checked against training's.
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
from pathlib import Path

import numpy as np
import onnx
import torch

from . import CONTRACT_VERSION, SPARSE_REDUCTION, sensors
from .data import TumSequence, pose_input, resize_depth, resize_rgb8
from .model import DFineNet
from .onnx_passes import constant_resize_scales
from .train import load_averaged_model

OPSET = 17
DEPTH_FACTOR_U16 = 5000.0


class _DepthGraph(torch.nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, rgb, sparse):
        return self.net(rgb, sparse)


def git_revision() -> str:
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=here, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", str(here)], cwd=here, capture_output=True, text=True, check=True).stdout.strip()
        return rev + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def metadata(model: DFineNet, graph: str, training_data: str, revision: str) -> dict[str, str]:
    (dh, dw), (ph, pw) = model.depth_size, model.pose_size
    return {
        "dfinenet.contract_version": CONTRACT_VERSION,
        "dfinenet.graph": graph,
        "dfinenet.depth_height": str(dh),
        "dfinenet.depth_width": str(dw),
        "dfinenet.pose_height": str(ph),
        "dfinenet.pose_width": str(pw),
        "dfinenet.input_scale": repr(model.input_scale),
        "dfinenet.normalisation": "(pixel/255-0.5)/0.5",
        "dfinenet.sparse_reduction": SPARSE_REDUCTION,
        "dfinenet.pose_convention": "sfmlearner-xyz;T_prev_from_cur;tx,ty,tz,rx,ry,rz;m,rad",
        "dfinenet.training_data": training_data,
        "dfinenet.git_revision": revision,
        "dfinenet.config": model.config,
    }


def _to_onnx(module: torch.nn.Module, args: tuple, inputs: list[str], outputs: list[str], meta: dict[str, str], name: str) -> onnx.ModelProto:
    buf = io.BytesIO()
    torch.onnx.export(module, args, buf, dynamo=False, opset_version=OPSET, input_names=inputs, output_names=outputs, do_constant_folding=True)
    m = onnx.load_from_string(buf.getvalue())
    m.graph.name = name
    m.producer_name = "dfinenet_train"
    del m.metadata_props[:]
    for k, v in meta.items():
        m.metadata_props.add(key=k, value=v)
    constant_resize_scales(m)  # tract's fast upsampling (design §8a)
    left = [n.op_type for n in m.graph.node if n.op_type == "BatchNormalization"]
    if left:
        raise RuntimeError(f"{name}: {len(left)} BatchNormalization nodes were not folded")
    onnx.checker.check_model(m, full_check=True)
    return m


def export(model: DFineNet, out: Path, training_data: str, revision: str | None = None) -> tuple[Path, Path]:
    model.eval()
    revision = revision or git_revision()
    (dh, dw), (ph, pw) = model.depth_size, model.pose_size
    out.mkdir(parents=True, exist_ok=True)
    pose_net = model.pose_net
    pose_net.export_pose_only = True
    try:
        with torch.no_grad():
            depth = _to_onnx(_DepthGraph(model.depth_net), (torch.zeros(1, 3, dh, dw), torch.zeros(1, 1, dh, dw)), ["rgb", "sparse"], ["depth"], metadata(model, "depth", training_data, revision), f"dfinenet_{model.config}_depth")
            pose = _to_onnx(pose_net, (torch.zeros(1, 6, ph, pw),), ["frames"], ["pose"], metadata(model, "pose", training_data, revision), f"dfinenet_{model.config}_pose")
    finally:
        pose_net.export_pose_only = False
    paths = (out / "depth.onnx", out / "pose.onnx")
    paths[0].write_bytes(depth.SerializeToString())
    paths[1].write_bytes(pose.SerializeToString())
    return paths


def reference_frames(model: DFineNet, seq: TumSequence, out: Path, first: int = 0, seed: int = 7) -> dict:
    """Two frames at the model resolution and PyTorch's depth for each and pose for the pair."""
    model.eval()
    (h, w), (ph, pw) = model.depth_size, model.pose_size
    rng = np.random.default_rng(seed)
    ref = out / "reference"
    ref.mkdir(parents=True, exist_ok=True)
    frames, rgbs, timestamps = [], [], []
    for j, i in enumerate((first, first + 1)):
        rgb8 = resize_rgb8(seq.read_rgb(i), h, w).transpose(1, 2, 0).copy()
        gt = resize_depth(seq.read_depth(i), h, w)
        sparse_u16 = np.round(sensors.paper(gt, rng) * DEPTH_FACTOR_U16).clip(0, 65535).astype(np.uint16)
        rgb01 = torch.from_numpy(rgb8).permute(2, 0, 1).float()[None] / 255.0
        sparse_m = torch.from_numpy(sparse_u16.astype(np.float32))[None, None] / DEPTH_FACTOR_U16
        with torch.no_grad():
            depth = model.depth(rgb01, sparse_m)[0, 0].numpy().astype("<f4")
        (ref / f"frame{j}_rgb.u8").write_bytes(rgb8.tobytes())
        (ref / f"frame{j}_depth.u16le").write_bytes(sparse_u16.astype("<u2").tobytes())
        (ref / f"frame{j}_expected_depth.f32le").write_bytes(depth.tobytes())
        frames.append({"rgb": f"frame{j}_rgb.u8", "depth_u16": f"frame{j}_depth.u16le", "expected_depth_m": f"frame{j}_expected_depth.f32le"})
        rgbs.append(rgb01)
        timestamps.append(int(round(seq.timestamps[i] * 1e6)))
    model.pose_net.export_pose_only = True
    try:
        with torch.no_grad():
            pose = model.pose_net(pose_input(rgbs[1], rgbs[0], ph, pw))[0].double().tolist()
    finally:
        model.pose_net.export_pose_only = False
    reduction = _reduction_case(seq, first, h, w, ref, rng)
    manifest = {
        "width": w,
        "height": h,
        "depth_scale": DEPTH_FACTOR_U16,
        "timestamps_us": timestamps,
        "frames": frames,
        "expected_pose_frame1": pose,
        "tolerance": 1e-4,
        "reduction": reduction,
        "generator": f"PyTorch {torch.__version__} (dfinenet_train.export), frames {first},{first + 1} of {seq.root.name}, paper sensor seed {seed}",
    }
    (ref / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def _reduction_case(seq: TumSequence, i: int, h: int, w: int, ref: Path, rng: np.random.Generator) -> dict:
    """A sensor-resolution sparse map (a denser, noisy paper-protocol draw, so blocks hold
    several samples) and training's reduction of it, for the runtime's test of the same rule."""
    measured = sensors.paper(seq.read_depth(i), rng, keep=0.3, noise=0.1)
    raw = np.round(measured * DEPTH_FACTOR_U16).clip(0, 65535).astype("<u2")
    reduced = resize_depth(raw.astype(np.float32) / np.float32(DEPTH_FACTOR_U16), h, w).astype("<f4")
    (ref / "reduction_sensor_depth.u16le").write_bytes(raw.tobytes())
    (ref / "reduction_expected_m.f32le").write_bytes(reduced.tobytes())
    return {"width": int(raw.shape[1]), "height": int(raw.shape[0]), "depth_u16": "reduction_sensor_depth.u16le", "expected_m": "reduction_expected_m.f32le"}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m dfinenet_train.export", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True, nargs="+", help="one checkpoint, or several of one run to average (train.load_averaged_model)")
    ap.add_argument("--out", required=True, help="model folder: depth.onnx, pose.onnx, reference/")
    ap.add_argument("--training-data", default=None, help="dfinenet.training_data (default: the checkpoint's --data folders)")
    ap.add_argument("--reference-sequence", default=None, help="TUM-layout folder for the parity reference frames")
    ap.add_argument("--revision", default=None, help="dfinenet.git_revision (default: git rev-parse of train/)")
    a = ap.parse_args(argv)
    model, ckpt = load_averaged_model(a.checkpoint)
    training = a.training_data or "; ".join(Path(p).name for p in ckpt["args"]["data"]) + f"; {ckpt['step']} steps, sensor {ckpt['args']['sensor']}"
    paths = export(model, Path(a.out), training, a.revision)
    print(f"wrote {paths[0]} and {paths[1]}")
    if a.reference_sequence:
        reference_frames(model, TumSequence.open(a.reference_sequence), Path(a.out))
        print(f"wrote {Path(a.out) / 'reference'}")


if __name__ == "__main__":
    main()
