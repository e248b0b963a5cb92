"""Export follows the contract, and onnxruntime gives PyTorch's outputs (< 1e-4).

The third leg, the Rust runtime on the same input, is `tests/tests/shipped_model.rs`, which
reads the reference frames written here by the same code (models/*/reference/).
"""

import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from conftest import REPO
from dfinenet_train.data import TumSequence
from dfinenet_train.export import export, reference_frames
from dfinenet_train.model import DFineNet

SHIPPED = REPO / "models" / "dfinenet-rt"


def _ort_outputs(folder):
    m = json.loads((folder / "reference" / "manifest.json").read_text())
    h, w = m["height"], m["width"]
    depth = ort.InferenceSession(str(folder / "depth.onnx"), providers=["CPUExecutionProvider"])
    pose = ort.InferenceSession(str(folder / "pose.onnx"), providers=["CPUExecutionProvider"])
    meta = {p.key: p.value for p in onnx.load(str(folder / "depth.onnx")).metadata_props}
    scale = float(meta["dfinenet.input_scale"])
    rgbs, out = [], []
    for f in m["frames"]:
        rgb = np.fromfile(folder / "reference" / f["rgb"], np.uint8).reshape(h, w, 3).transpose(2, 0, 1)[None].astype(np.float32)
        sparse = np.fromfile(folder / "reference" / f["depth_u16"], "<u2").reshape(1, 1, h, w).astype(np.float32) / m["depth_scale"]
        rgb = (rgb / 255.0 - 0.5) / 0.5
        d = depth.run(None, {"rgb": rgb.astype(np.float32), "sparse": (sparse * scale).astype(np.float32)})[0]
        expected = np.fromfile(folder / "reference" / f["expected_depth_m"], "<f4").reshape(1, 1, h, w)
        out.append(np.abs(d - expected).max())
        rgbs.append(rgb)
    ph, pw = pose.get_inputs()[0].shape[2:]
    frames = torch.nn.functional.interpolate(torch.from_numpy(np.concatenate([rgbs[1], rgbs[0]], 1)), size=(ph, pw), mode="area").numpy()
    p = pose.run(None, {"frames": frames})[0][0]
    out.append(np.abs(p - np.array(m["expected_pose_frame1"])).max())
    return out


def _assert_constant_resize_scales(g):
    """Every Resize gets constant scales, never a size computed in the graph (tract lowers only
    the former to its fast upsampling)."""
    consts = {t.name for t in g.graph.initializer} | {o for n in g.graph.node if n.op_type == "Constant" for o in n.output}
    for n in g.graph.node:
        if n.op_type == "Resize":
            assert len(n.input) == 3 and n.input[2] in consts, f"{n.name}: {list(n.input)}"
    assert not [n for n in g.graph.node if n.op_type == "Shape"]


@pytest.mark.parametrize("config", ["realtime", "realtime-gain"])  # realtime-gain has realtime-smooth's layers
def test_fresh_export_matches_pytorch_in_onnxruntime(sim_sequence, tmp_path, config):
    torch.manual_seed(1)
    model = DFineNet(config)
    torch.nn.init.normal_(model.depth_net.head.pred.weight, 0.0, 0.01)  # every prediction map in play
    model.train()
    with torch.no_grad():  # non-trivial BatchNorm statistics, so folding is exercised
        for _ in range(3):
            model.depth_net(torch.randn(2, 3, 240, 320), torch.rand(2, 1, 240, 320))
            model.pose_net(torch.randn(2, 6, 120, 160))
    depth_path, pose_path = export(model, tmp_path, "test data", "test-rev")
    reference_frames(model, TumSequence.open(sim_sequence), tmp_path)
    for p, graph in ((depth_path, "depth"), (pose_path, "pose")):
        g = onnx.load(str(p))
        meta = {x.key: x.value for x in g.metadata_props}
        assert meta["dfinenet.graph"] == graph and meta["dfinenet.depth_height"] == "240" and meta["dfinenet.pose_width"] == "160"
        assert g.opset_import[0].version == 17
        assert not [n for n in g.graph.node if n.op_type == "BatchNormalization"]
        _assert_constant_resize_scales(g)
    assert [o.name for o in onnx.load(str(pose_path)).graph.output] == ["pose"]
    assert max(_ort_outputs(tmp_path)) < 1e-4


def test_shipped_model_matches_its_pytorch_reference_in_onnxruntime():
    assert (SHIPPED / "depth.onnx").exists(), "models/dfinenet-rt is missing"
    assert max(_ort_outputs(SHIPPED)) < 1e-4
    _assert_constant_resize_scales(onnx.load(str(SHIPPED / "depth.onnx")))
