"""The classical fill the depth net starts from (docs/design.md §4, contract version 2).

Pull-push interpolation of a sparse map: *pull* builds a pyramid of (sum of depth, count of
samples) with 2×2 sums, *push* walks back down, keeping each level's own mean where it has
samples and taking the coarser level's value where it has none. A pixel with a sample keeps
its value exactly; a hole gets the mean of the samples in the smallest aligned block around
it that has any. A coarsest-level block without samples (a hole wider than 16 pixels at
320×240: a stereo hole in a white wall, the space between 16-beam scan lines, most of the
image under a few hundred visual-inertial points) takes the sample mean of its 3×3 coarse
neighbourhood, grown one block per step for ``SPREAD_STEPS`` steps, so it gets the depth of
the nearest region that has samples; only beyond that reach the mean of all samples. With the
global mean there, the fill of such a hole was the depth of the whole image, and the net's
answer in holes beyond 16 pixels was 2.5× worse than copying the nearest sample (model card).

It is written with AvgPool, Div, Where and nearest ×2 upsampling only, so it is exported into
the depth graph and runs in the runtime exactly as in training — one rule, no copy. Depth is
in whatever unit the caller uses (the graph works in metres).

The smooth fill beside it is the mean of the samples in the 5×5 blocks of 4×4 pixels around
a pixel's block (a normalised box filter at quarter resolution, upsampled nearest), the
pull-push fill where those have none. Pull-push keeps every sample and spreads it over its
neighbourhood, so under noisy input (σ = 0.5·D) it is as noisy as its samples: 515 mm RMSE on
30 frames of TUM fr1_xyz against 112 mm for the smooth fill; with accurate input it is the
other way round (51 against 85 mm). The net chooses between the two per pixel. At quarter
resolution, because tract's AvgPool is slow at full resolution: a 15-pixel separable window
at 320×240 cost 0.9 ms per pass, four passes.

The sample gain (``sample_gain``) comes after the net: where the input is accurate, the
net's depth is corrected towards its samples by the mean relative residual sample/depth − 1
of the samples in a 5×5 window, as a gain. Whether the input is accurate is read from the
samples themselves: how far each sample's residual lies from its window's mean, averaged over
the image, is below 0.01 for clean 7 %, LiDAR, ToF and stereo input (real and simulated), 0.02
with 5 % noise, 0.045 with 10 % and 0.35 under the paper protocol (σ = 0.5·D); the correction
is applied in full below 0.025, not at all above 0.05, in proportion between. With noisy
samples a local mean of residuals is noise, not a correction (measured: applied in full it
tripled the paper protocol's RMSE).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

# 240×320 → 15×20 after four halvings; the next level would have odd sizes
DEFAULT_LEVELS = 4
# steps of the coarsest level's 3×3 spread: 8 blocks reach 128 pixels at 320×240 (the band
# above and below a 16-beam LiDAR's ±15°, or a white wall seen by stereo, is 3–5 blocks);
# each step is 7 small graph nodes on 3×15×20 values: the eight cost about 0.1 ms of the depth
# graph in tract (docs/latency.md)
SPREAD_STEPS = 8
_EPS = 1e-6


SMOOTH_BLOCK, SMOOTH_BLOCKS = 4, 5


def smooth_fill(sparse: torch.Tensor, fill: torch.Tensor, block: int = SMOOTH_BLOCK, blocks: int = SMOOTH_BLOCKS) -> torch.Tensor:
    """Mean of the samples of `sparse` [B,1,H,W] (≤ 0 = missing) in the `blocks`×`blocks`
    aligned blocks of block×block pixels around each pixel's block (`blocks` odd; H and W
    divisible by `block`), `fill` where those hold none."""
    valid = (sparse > 0).to(sparse.dtype)
    # sums per block, then per window of blocks (the averaging factors cancel in the ratio)
    total, count = F.avg_pool2d(sparse * valid, block), F.avg_pool2d(valid, block)
    total, count = F.avg_pool2d(total, blocks, 1, blocks // 2), F.avg_pool2d(count, blocks, 1, blocks // 2)
    mean = F.interpolate(total / count.clamp(min=_EPS), scale_factor=float(block), mode="nearest")
    count = F.interpolate(count, scale_factor=float(block), mode="nearest")
    return torch.where(count > 0, mean, fill)


GAIN_WINDOW = 5
GAIN_FULL_BELOW, GAIN_NONE_ABOVE = 0.025, 0.05  # mean scatter of the samples' residuals
GAIN_LIMITS = (-0.5, 1.0)  # the correction never halves or more than doubles a pixel's depth


def sample_gain(depth: torch.Tensor, sparse: torch.Tensor, window: int = GAIN_WINDOW) -> torch.Tensor:
    """`depth` [B,1,H,W] (> 0) times 1 + g·R: R the mean of sample/depth − 1 over the samples
    of `sparse` (≤ 0 = missing, same unit) in the window×window around each pixel (0 where
    none), g ∈ [0, 1] per image from how far the samples' residuals scatter around R."""
    valid = (sparse > 0).to(depth.dtype)
    residual = valid * (sparse / depth - 1.0)
    # one 2-channel box filter; where the window has no sample both sums are 0 and so is R.
    # As two depthwise convolutions of ones, not AvgPool: in tract a 5×5 AvgPool of these
    # two 240×320 maps took 2.7 ms, the separable depthwise pair 0.13 ms
    x = torch.cat([residual, valid], 1)
    row, col = torch.ones(2, 1, 1, window, dtype=x.dtype), torch.ones(2, 1, window, 1, dtype=x.dtype)
    sums = F.conv2d(F.conv2d(x, row, padding=(0, window // 2), groups=2), col, padding=(window // 2, 0), groups=2)
    local = (sums[:, 0:1] / sums[:, 1:2].clamp(min=_EPS)).clamp(*GAIN_LIMITS)
    # the scatter, not the residual itself: a net that is off by 10 % everywhere has residuals
    # of 0.1 from accurate samples, which still agree with each other
    scatter = (valid * (residual - local).abs()).sum((1, 2, 3), keepdim=True) / valid.sum((1, 2, 3), keepdim=True).clamp(min=1.0)
    g = ((GAIN_NONE_ABOVE - scatter) / (GAIN_NONE_ABOVE - GAIN_FULL_BELOW)).clamp(0.0, 1.0)
    return depth * (1.0 + g * local)


def spread_coarse(total: torch.Tensor, count: torch.Tensor, steps: int = SPREAD_STEPS) -> tuple[torch.Tensor, torch.Tensor]:
    """Blocks without samples (count 0) take the count-weighted mean of their 3×3
    neighbourhood's filled blocks, `steps` times; blocks with samples keep theirs. A filled
    block's count is its filled neighbours' mean count, so counts do not shrink as the
    spread goes on (a neighbourhood sum would, by up to 9× a step, below float precision)."""
    x = torch.cat([total, count, (count > 0).to(count.dtype)], 1)
    for _ in range(steps):
        # one 3-channel pool per step; dividing by the share of filled neighbours turns
        # the pooled (total, count) into their mean over the filled ones, and the share into 1
        pooled = F.avg_pool2d(x, 3, 1, 1)
        spread = pooled / pooled[:, 2:3].clamp(min=_EPS)
        x = torch.where(x[:, 2:3] > 0, x, spread)
    return x[:, 0:1], x[:, 1:2]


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
    pyramid[-1] = spread_coarse(total, count)
    estimate = None
    for total, count in reversed(pyramid):
        coarser = everywhere if estimate is None else F.interpolate(estimate, scale_factor=2.0, mode="nearest")
        estimate = torch.where(count > 0, total / count.clamp(min=_EPS), coarser)
    return estimate
