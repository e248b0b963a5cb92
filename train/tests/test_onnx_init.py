"""The shipped graphs' weights go back into PyTorch exactly: a model initialised from
models/dfinenet-rt (``onnx_init``) reproduces the shipped reference outputs, in inference mode
and in training mode with frozen BatchNorm (how ``train --init-onnx`` runs it)."""

import json

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from conftest import REPO
from dfinenet_train.model import DFineNet
from dfinenet_train.onnx_init import load_onnx_weights

SHIPPED = REPO / "models" / "dfinenet-rt"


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
    model = DFineNet("realtime")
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


def test_the_lean_configuration_starts_from_the_shipped_graphs_without_ref0():
    model = DFineNet("realtime-lean")
    summary = load_onnx_weights(model, SHIPPED)
    # the depth graph's ref0 is left out and every convolution of the lean depth net came
    # from the graph: nothing of it is fresh
    assert "depth.onnx: 13 convolutions (graph of config 'realtime'; left out: ref0.0; extended: none; fresh: none)" in summary, summary
    shipped = DFineNet("realtime")
    load_onnx_weights(shipped, SHIPPED)
    assert torch.equal(model.depth_net.enc1[0].weight, shipped.depth_net.enc1[0].weight)
    assert isinstance(model.depth_net.ref0, torch.nn.Identity)


def test_the_smooth_configuration_extends_the_shipped_prediction_layer():
    model = DFineNet("realtime-smooth")
    summary = load_onnx_weights(model, SHIPPED)
    assert "depth.onnx: 13 convolutions (graph of config 'realtime'; left out: none; extended: head.pred; fresh: none)" in summary, summary
    shipped = DFineNet("realtime")
    load_onnx_weights(shipped, SHIPPED)
    mine, theirs = model.depth_net.head.pred, shipped.depth_net.head.pred
    assert torch.equal(mine.weight[:8], theirs.weight) and torch.equal(mine.bias[:8], theirs.bias)
    assert not mine.weight[8:].any() and not mine.bias[8:].any()  # β starts at 0: the shipped net
    model.eval(), shipped.eval()
    rgb, sparse = torch.rand(1, 3, 240, 320), torch.rand(1, 1, 240, 320) * (torch.rand(1, 1, 240, 320) < 0.07)
    with torch.no_grad():
        assert torch.allclose(model.depth(rgb, sparse), shipped.depth(rgb, sparse), rtol=1e-5, atol=1e-6)

