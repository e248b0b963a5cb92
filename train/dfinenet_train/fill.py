"""The classical fill the depth net starts from (docs/design.md §4, contract version 2).

Pull-push interpolation of a sparse map: *pull* builds a pyramid of (sum of depth, count of
samples) with 2×2 sums, *push* walks back down, keeping each level's own mean where it has
samples and taking the coarser level's value where it has none. A pixel with a sample keeps
its value exactly; a hole gets the mean of the samples in the smallest aligned block around
it that has any; the coarsest level falls back to the mean of all samples.

It is written with AvgPool, Div, Where and nearest ×2 upsampling only, so it is exported into
the depth graph and runs in the runtime exactly as in training — one rule, no copy. Depth is
in whatever unit the caller uses (the graph works in metres).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

# 240×320 → 15×20 after four halvings; the next level would have odd sizes
DEFAULT_LEVELS = 4
_EPS = 1e-6


def pull_push(sparse: torch.Tensor, levels: int = DEFAULT_LEVELS) -> torch.Tensor:
    """Dense fill of `sparse` [B,1,H,W] (≤ 0 = missing); H and W divisible by 2**levels."""
    h, w = sparse.shape[-2:]
    if h % (1 << levels) or w % (1 << levels):
        raise ValueError(f"pull_push: {w}×{h} is not divisible by 2^{levels}")
    valid = (sparse > 0).to(sparse.dtype)
    total, count = sparse * valid, valid
    pyramid = [(total, count)]
    for _ in range(levels):
        # average pooling of both keeps the ratio total/count the block's sample mean
        total, count = F.avg_pool2d(total, 2), F.avg_pool2d(count, 2)
        pyramid.append((total, count))
    everywhere = total.sum((2, 3), keepdim=True) / count.sum((2, 3), keepdim=True).clamp(min=_EPS)
    estimate = None
    for total, count in reversed(pyramid):
        coarser = everywhere if estimate is None else F.interpolate(estimate, scale_factor=2.0, mode="nearest")
        estimate = torch.where(count > 0, total / count.clamp(min=_EPS), coarser)
    return estimate
