"""Weights of an exported model folder (depth.onnx, pose.onnx) back into a trainable DFineNet.

A checkpoint lives outside the repository and can be lost with the machine it was on; the
exported graphs are committed. Fine-tuning a shipped model therefore starts from its ONNX
files (``train --init-onnx models/dfinenet-rt``).

Every convolution of the exported graph is named after its module (``/net/enc1/enc1.0/Conv``
→ ``depth_net.enc1.0``, ``/encoder.0/encoder.0.0/Conv`` → ``pose_net.encoder.0.0``). Export
folded each BatchNorm into the convolution before it, so the folded weight and bias go back
into the convolution and its BatchNorm becomes the identity: scale 1, shift = the folded bias
when the convolution has none, running mean 0, running variance 1 − ε (so that
√(var + ε) = 1). The network then computes exactly what the graph computes **as long as the
BatchNorms stay in inference mode**: batch statistics would change every feature map, so a run
started this way trains with frozen BatchNorm statistics (``DFineNet.freeze_batchnorm``), and
its scale and shift still learn.

What export drops cannot come back: the pose net's explainability-mask decoder starts afresh.

A graph of a configuration the model's is made to fine-tune from (``FINE_TUNES_FROM``, by
the graph's ``dfinenet.config`` metadata) may initialise it too: then the convolutions both
have, same name and shape, are copied, the graph's others are left out, and the model's own
others keep their fresh initialisation — all named in the summary. Otherwise every
convolution of the graph must match one of the model's.
"""

from __future__ import annotations

from pathlib import Path

import onnx
import torch
import torch.nn as nn
from onnx import numpy_helper

from .model import DFineNet

# configuration → the configurations whose exported graphs it may start from (nets.py)
FINE_TUNES_FROM = {"realtime-lean": {"realtime"}, "realtime-smooth": {"realtime"}, "realtime-gain": {"realtime-smooth"}}

# graph → the submodule of DFineNet its node names are relative to, and their prefix
GRAPHS = (("depth.onnx", "depth_net", "/net/"), ("pose.onnx", "pose_net", "/"))


def _module_path(scope: str) -> str:
    """``enc2/enc2.0/enc2.0.0`` → ``enc2.0.0`` (a Sequential's children carry the full
    path), ``head/pred`` → ``head.pred`` (an attribute's do not)."""
    path = ""
    for part in scope.split("/"):
        path = part if not path or part.startswith(path + ".") else f"{path}.{part}"
    return path


def _conv_modules(graph: onnx.GraphProto, prefix: str) -> list[tuple[str, list[str]]]:
    """(module path, [weight, bias] initialiser names) of every Conv node with learned
    weights; a convolution whose weights are a Constant node is a fixed filter of the graph
    (the sample gain's box), with nothing to load."""
    learned = {t.name for t in graph.initializer}
    out = []
    for node in graph.node:
        if node.op_type != "Conv" or node.input[1] not in learned:
            continue
        if not node.name.startswith(prefix) or not node.name.endswith("/Conv"):
            raise ValueError(f"Conv node '{node.name}' is not named after a module")
        out.append((_module_path(node.name[len(prefix) : -len("/Conv")]), list(node.input[1:])))
    return out


def _following_batchnorm(root: nn.Module, path: str) -> nn.BatchNorm2d | None:
    """The BatchNorm right after the convolution at `path` in its nn.Sequential, if any."""
    parent_path, _, index = path.rpartition(".")
    if not index.isdigit():
        return None
    parent = root.get_submodule(parent_path)
    if isinstance(parent, nn.Sequential) and int(index) + 1 < len(parent):
        nxt = parent[int(index) + 1]
        if isinstance(nxt, nn.BatchNorm2d):
            return nxt
    return None


def _graph_config(proto: onnx.ModelProto) -> str | None:
    return next((p.value for p in proto.metadata_props if p.key == "dfinenet.config"), None)


def _conv_of(root: nn.Module, path: str) -> nn.Conv2d | None:
    try:
        module = root.get_submodule(path)
    except AttributeError:
        return None
    return module if isinstance(module, nn.Conv2d) else None


def _extends(mine: torch.Size, theirs: torch.Size) -> bool:
    """Whether a convolution of shape `mine` has `theirs`'s inputs and kernel and more outputs."""
    return len(mine) == len(theirs) and mine[1:] == theirs[1:] and mine[0] > theirs[0]


def load_onnx_weights(model: DFineNet, folder: str | Path) -> str:
    """Copies every convolution of `folder`'s graphs into `model` (those both have, when
    the graphs are of another configuration); returns a summary."""
    folder = Path(folder)
    done = []
    for file, attr, prefix in GRAPHS:
        proto = onnx.load(str(folder / file))
        graph = proto.graph
        theirs = _graph_config(proto)
        partial = theirs is not None and theirs in FINE_TUNES_FROM.get(model.config, set())
        init = {t.name: torch.from_numpy(numpy_helper.to_array(t).copy()) for t in graph.initializer}
        root = getattr(model, attr)
        convs, left_out, extended = [], [], []
        for path, names in _conv_modules(graph, prefix):
            conv = _conv_of(root, path)
            weight = init[names[0]]
            if partial and conv is not None and _extends(conv.weight.shape, weight.shape):
                # more output maps of the same inputs (a prediction layer that predicts one
                # more thing): the graph's maps are the first ones, the rest keep their init
                with torch.no_grad():
                    conv.weight[: weight.shape[0]].copy_(weight)
                    if conv.bias is not None and len(names) > 1:
                        conv.bias[: weight.shape[0]].copy_(init[names[1]])
                extended.append(path)
                continue
            if conv is None or conv.weight.shape != weight.shape:
                if not partial:
                    mine = "no such convolution" if conv is None else f"shape {tuple(conv.weight.shape)}"
                    raise ValueError(f"{file}: {path} has shape {tuple(weight.shape)}, the model {mine}")
                left_out.append(path)
                continue
            convs.append(path)
            bias = init[names[1]] if len(names) > 1 else torch.zeros(weight.shape[0])
            bn = _following_batchnorm(root, path)
            with torch.no_grad():
                conv.weight.copy_(weight)
                if conv.bias is not None:
                    conv.bias.copy_(bias)
                    shift = torch.zeros_like(bias)
                else:
                    shift = bias
                if bn is not None:
                    bn.weight.fill_(1.0)
                    bn.bias.copy_(shift)
                    bn.running_mean.zero_()
                    bn.running_var.fill_(1.0 - bn.eps)
                elif conv.bias is None:
                    raise ValueError(f"{file}: {path} has a folded bias but neither a bias nor a BatchNorm")
        summary = f"{file}: {len(convs)} convolutions"
        if partial:
            fresh = [n for n, m in root.named_modules() if isinstance(m, nn.Conv2d) and n not in convs + extended]
            summary += (
                f" (graph of config '{theirs}'; left out: {', '.join(left_out) or 'none'}; "
                f"extended: {', '.join(extended) or 'none'}; fresh: {', '.join(fresh) or 'none'})"
            )
        done.append(summary)
    return "; ".join(done)
