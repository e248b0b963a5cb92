"""Depth net + pose net as one trainable unit: a batch of pairs in, losses out."""

from __future__ import annotations

import torch
import torch.nn as nn

from . import INPUT_SCALE_INDOOR, losses, nets
from .data import normalise_rgb, pose_input
from .geometry import pose_vec_to_matrix


class DFineNet(nn.Module):
    def __init__(self, config: str = "realtime", input_scale: float = INPUT_SCALE_INDOOR, depth_size=None, pose_size=None):
        super().__init__()
        self.config = config
        self.depth_net, self.pose_net = nets.build(config, input_scale)
        default_depth, default_pose = nets.RESOLUTIONS[config]
        self.depth_size = tuple(depth_size or default_depth)
        self.pose_size = tuple(pose_size or default_pose)
        self.input_scale = input_scale
        self.frozen_batchnorm = False
        self.loss_weights = dict(losses.WEIGHTS)  # a training stage may change them (train.py --loss-weight)

    def freeze_batchnorm(self) -> "DFineNet":
        """Keeps every BatchNorm in inference mode, also under ``train()``: its running
        statistics are used and never updated, its scale and shift still learn. Needed when
        the weights come from an exported graph (``onnx_init``), whose BatchNorms were folded."""
        self.frozen_batchnorm = True
        return self.train(self.training)

    def train(self, mode: bool = True) -> "DFineNet":
        super().train(mode)
        if self.frozen_batchnorm:
            for m in self.modules():
                if isinstance(m, nn.modules.batchnorm._BatchNorm):
                    m.eval()
        return self

    def depth(self, rgb01: torch.Tensor, sparse_m: torch.Tensor) -> torch.Tensor:
        """Dense depth (m) from RGB in 0..1 and sparse depth in metres — the contract's graph."""
        return self.depth_net(normalise_rgb(rgb01), sparse_m * self.input_scale)

    def forward(self, batch: dict[str, torch.Tensor]):
        b = batch["rgb_cur"].shape[0]
        # both frames of every pair through the depth net in one batch (one BatchNorm batch)
        d = self.depth(torch.cat([batch["rgb_prev"], batch["rgb_cur"]]), torch.cat([batch["sparse_prev"], batch["sparse_cur"]]))
        depth_prev, depth_cur = d[:b], d[b:]
        pose, masks = self.pose_net(pose_input(batch["rgb_cur"], batch["rgb_prev"], *self.pose_size))
        pair = losses.PairInputs(batch["rgb_prev"], batch["rgb_cur"], batch["sparse_prev"], batch["sparse_cur"], batch["k"])
        loss, terms = losses.total_loss(pair, depth_prev, depth_cur, batch["gt_prev"], batch["gt_cur"], pose_vec_to_matrix(pose), masks, self.loss_weights)
        return loss, terms, depth_cur, pose
