"""The shipped graphs' weights go back into PyTorch exactly: a model initialised from
models/dfinenet-rt (``onnx_init``) reproduces the shipped reference outputs, in inference mode
and in training mode with frozen BatchNorm (how ``train --init-onnx`` runs it)."""

import json

import numpy as np
import pytest
import torch
import torch.nn.functional as F

import onnx

from conftest import REPO
from dfinenet_train.export import export
from dfinenet_train.model import DFineNet
from dfinenet_train.onnx_init import _graph_config, load_onnx_weights

SHIPPED = REPO / "models" / "dfinenet-rt"
SHIPPED_CONFIG = _graph_config(onnx.load(str(SHIPPED / "depth.onnx")))


def _reference():
    m = json.loads((SHIPPED / "reference" / "manifest.json").read_text())
    h, w = m["height"], m["width"]
    frames = []
    for f in m["frames"]:
        rgb = np.fromfile(SHIPPED / "reference" / f["rgb"], np.uint8).reshape(h, w, 3).transpose(2, 0, 1)[None]
        sparse = np.fromfile(SHIPPED / "reference" / f["depth_u16"], "<u2").reshape(1, 1, h, w) / m["depth_scale"]
        expected = np.fromfile(SHIPPED / "reference" / f["expected_depth_m"], "<f4").reshape(1, 1, h, w)
        frames.append((torch.from_numpy(rgb / 255.0).float(), torch.from_numpy(sparse).float(), torch.from_numpy(expected)))
    return m, frames


@pytest.mark.parametrize("mode", ["eval", "train_frozen_batchnorm"])
def test_model_from_shipped_onnx_reproduces_the_reference(mode):
    m, frames = _reference()
    model = DFineNet(SHIPPED_CONFIG)
    summary = load_onnx_weights(model, SHIPPED)
    assert "depth.onnx" in summary and "pose.onnx" in summary
    if mode == "eval":
        model.eval()
    else:
        model.freeze_batchnorm().train()
        assert not any(b.training for b in model.modules() if isinstance(b, torch.nn.BatchNorm2d))
    with torch.no_grad():
        for rgb, sparse, expected in frames:
            assert (model.depth(rgb, sparse) - expected).abs().max() < 1e-4
        norm = [(rgb - 0.5) / 0.5 for rgb, _, _ in frames]
        ph, pw = model.pose_size
        pose_in = F.interpolate(torch.cat([norm[1], norm[0]], 1), size=(ph, pw), mode="area")
        model.pose_net.export_pose_only = True
        pose = model.pose_net(pose_in)[0]
    assert (pose - torch.tensor(m["expected_pose_frame1"])).abs().max() < 1e-4


def test_a_graph_of_another_shape_is_refused(tmp_path):
    model = DFineNet("paper")
    with pytest.raises((ValueError, AttributeError)):
        load_onnx_weights(model, SHIPPED)


@pytest.fixture(scope="module")
def realtime_graphs(tmp_path_factory):
    """Graphs of configuration ``realtime`` (random weights, BatchNorm statistics moved off the
    identity) and a ``realtime`` model initialised from them."""
    torch.manual_seed(11)
    source = DFineNet("realtime")
    torch.nn.init.normal_(source.depth_net.head.pred.weight, 0.0, 0.01)  # not the zero start
    source.train()
    with torch.no_grad():
        for _ in range(2):
            source.depth_net(torch.randn(1, 3, 240, 320), torch.rand(1, 1, 240, 320))
    folder = tmp_path_factory.mktemp("realtime")
    export(source, folder, "test", revision="test")
    model = DFineNet("realtime")
    load_onnx_weights(model, folder)
    return folder, model


def test_the_lean_configuration_starts_from_realtime_graphs_without_ref0(realtime_graphs):
    folder, realtime = realtime_graphs
    model = DFineNet("realtime-lean")
    summary = load_onnx_weights(model, folder)
    # the depth graph's ref0 is left out and every convolution of the lean depth net came
    # from the graph: nothing of it is fresh
    assert "depth.onnx: 13 convolutions (graph of config 'realtime'; left out: ref0.0; extended: none; fresh: none)" in summary, summary
    assert torch.equal(model.depth_net.enc1[0].weight, realtime.depth_net.enc1[0].weight)
    assert isinstance(model.depth_net.ref0, torch.nn.Identity)


def test_the_smooth_configuration_extends_the_prediction_layer_of_realtime_graphs(realtime_graphs):
    folder, realtime = realtime_graphs
    model = DFineNet("realtime-smooth")
    summary = load_onnx_weights(model, folder)
    assert "depth.onnx: 13 convolutions (graph of config 'realtime'; left out: none; extended: head.pred; fresh: none)" in summary, summary
    mine, theirs = model.depth_net.head.pred, realtime.depth_net.head.pred
    assert torch.equal(mine.weight[:8], theirs.weight) and torch.equal(mine.bias[:8], theirs.bias)
    assert not mine.weight[8:].any() and not mine.bias[8:].any()  # β starts at 0: the realtime net
    model.eval(), realtime.eval()
    rgb, sparse = torch.rand(1, 3, 240, 320), torch.rand(1, 1, 240, 320) * (torch.rand(1, 1, 240, 320) < 0.07)
    with torch.no_grad():
        assert torch.allclose(model.depth(rgb, sparse), realtime.depth(rgb, sparse), rtol=1e-5, atol=1e-6)

