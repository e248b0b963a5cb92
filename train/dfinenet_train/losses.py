"""The paper's four losses (§IV) and their weighted sum.

L = α·L_D + β·L_Epho + γ·L_smo + θ·L_E with (α, β, γ, θ) = (1.0, 0.1, 0.1, 0.2), plus our
additions ρ·L_rel + φ·L_fill with ρ = φ = 1.0.

- L_D, supervised: squared error on pixels with valid ground truth (mean over those pixels,
  as Ma et al.'s masked MSE; the paper writes the sum), in metres².
- L_Epho, masked photometric: at scales s = 1..4 (full, 1/2, 1/4, 1/8 of the depth
  resolution), both warp directions — the current view synthesised from the previous image
  with the current depth and T_prev←cur, and the previous view from the current image with
  the previous depth and T_cur←prev — L1 on pixels *without input depth* that project inside
  the other image, weighted by the explainability mask Ê^(s) and by 1/(2s) as the paper's σI.
- L_smo: L1 of the second-order gradients (xx, yy, xy) of inverse depth at the same scales
  with the same 1/(2s) weights; inverse depth so that any plane costs exactly 0.
- L_E: binary cross-entropy of Ê^(s) against 1 (SfMLearner), so the mask cannot collapse to 0.
- L_rel (not in the paper): mean |pred − gt| / gt on the same pixels. L_D in metres² is
  ruled by the noisiest inputs and the farthest pixels; trading a few centimetres of error on
  accurate input for decimetres on noisy input lowers it. The relative term makes the
  accurate-input case count in proportion, so the net keeps what interpolation already gets
  right (the model card's "never worse than interpolation").
- L_fill (not in the paper): per image, the RMSE of the prediction divided by the RMSE of the
  classical fill of the same input (``fill.pull_push``, what the graph starts from), averaged
  over the batch. It is the model card's own yardstick — "how much better than interpolation"
  — and it weighs every image alike whatever its sensor: an image whose input is accurate has
  a small fill error, so every millimetre the net adds there costs as much as a decimetre
  where the input is noisy. The denominator is floored at 2 cm so an almost exact fill does
  not blow the term up.
- L_grad (not in the paper; weight 0 unless a stage sets it, ``--loss-weight gradient=…``):
  multi-scale gradient matching of log depth (Li & Snavely, MegaDepth 2018) — the L1 of the
  horizontal and vertical differences of log(pred) − log(gt) between valid neighbours, at
  full, 1/2, 1/4 and 1/8 resolution (subsampled). A step the ground truth has and the
  prediction blurs leaves a difference at every scale, so the term asks for depth edges
  where the per-pixel terms, which a blur costs only on the few pixels beside the step,
  barely do; it is scale-invariant, so near and far edges count alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from .fill import pull_push
from .geometry import invert_rigid, inverse_warp, scale_intrinsics

SCALES = 4
WEIGHTS = {"supervised": 1.0, "relative": 1.0, "vs_fill": 1.0, "gradient": 0.0, "photometric": 0.1, "smoothness": 0.1, "mask": 0.2}
FILL_RMSE_FLOOR_M = 0.02
TERMS = tuple(WEIGHTS)


def supervised_loss(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Masked L2: only pixels where the ground truth is valid (> 0 and finite) count."""
    valid = torch.isfinite(gt) & (gt > 0)
    if not bool(valid.any()):
        return pred.sum() * 0.0
    return ((pred - torch.where(valid, gt, torch.zeros_like(gt)))[valid] ** 2).mean()


def relative_loss(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Masked mean absolute relative error |pred − gt| / gt."""
    valid = torch.isfinite(gt) & (gt > 0)
    if not bool(valid.any()):
        return pred.sum() * 0.0
    g = torch.where(valid, gt, torch.ones_like(gt))
    return ((pred - g).abs() / g)[valid].mean()


def fill_ratio_loss(pred: torch.Tensor, gt: torch.Tensor, sparse: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of RMSE(pred) / max(RMSE(fill of `sparse`), floor), each image's
    RMSE over its own valid ground truth; images without any valid pixel are left out."""
    valid = (torch.isfinite(gt) & (gt > 0)).to(pred.dtype)
    g = torch.where(valid > 0, gt, torch.zeros_like(gt))
    n = valid.sum((1, 2, 3))
    keep = n > 0
    if not bool(keep.any()):
        return pred.sum() * 0.0
    with torch.no_grad():
        fill = pull_push(sparse)
        fill_rmse = (((fill - g) ** 2 * valid).sum((1, 2, 3)) / n.clamp(min=1)).sqrt().clamp(min=FILL_RMSE_FLOOR_M)
    rmse = (((pred - g) ** 2 * valid).sum((1, 2, 3)) / n.clamp(min=1) + 1e-12).sqrt()
    return (rmse / fill_rmse)[keep].mean()


def gradient_loss(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Mean over scales of the L1 of the neighbour differences of log(pred) − log(gt), on
    pairs whose two ground-truth pixels are valid; 0 without any such pair."""
    valid = torch.isfinite(gt) & (gt > 0)
    log_ratio = torch.where(valid, torch.log(pred.clamp(min=1e-3)) - torch.log(torch.where(valid, gt, torch.ones_like(gt))), torch.zeros_like(pred))
    total = pred.sum() * 0.0
    for s in range(SCALES):
        r, v = _subsample(log_ratio, s), _subsample(valid, s)
        for dr, dv in (
            (r[..., :, 1:] - r[..., :, :-1], v[..., :, 1:] & v[..., :, :-1]),
            (r[..., 1:, :] - r[..., :-1, :], v[..., 1:, :] & v[..., :-1, :]),
        ):
            n = dv.sum()
            if int(n) > 0:
                total = total + (dr.abs() * dv).sum() / n
    return total / SCALES


def second_order_smoothness(depth: torch.Tensor) -> torch.Tensor:
    """Mean |∂²/∂x²| + |∂²/∂y²| + |∂²/∂x∂y| of inverse depth, [B,1,H,W]."""
    disp = 1.0 / depth.clamp(min=1e-3)
    dxx = disp[..., :, 2:] - 2 * disp[..., :, 1:-1] + disp[..., :, :-2]
    dyy = disp[..., 2:, :] - 2 * disp[..., 1:-1, :] + disp[..., :-2, :]
    dxy = disp[..., 1:, 1:] - disp[..., 1:, :-1] - disp[..., :-1, 1:] + disp[..., :-1, :-1]
    return dxx.abs().mean() + dyy.abs().mean() + dxy.abs().mean()


def _pyramid(x: torch.Tensor, s: int) -> torch.Tensor:
    return x if s == 0 else F.avg_pool2d(x, 2**s)


def _subsample(x: torch.Tensor, s: int) -> torch.Tensor:
    # the no-input-depth indicator is subsampled, not pooled: pooling a 7 % pattern over 8×8
    # blocks would mark almost every coarse pixel as "has input"
    f = 2**s
    return x[..., ::f, ::f]


def _mask_at(mask: torch.Tensor | None, h: int, w: int, channel: int) -> torch.Tensor | None:
    if mask is None:
        return None
    return F.interpolate(mask[:, channel : channel + 1], size=(h, w), mode="bilinear", align_corners=False)


def _weighted_l1(a: torch.Tensor, b: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    diff = (a - b).abs().mean(1, keepdim=True)
    return (diff * weight).sum() / weight.numel()


@dataclass
class PairInputs:
    """One batch of consecutive frames at the depth-graph resolution (prev = 1, cur = 2)."""

    rgb_prev: torch.Tensor  # [B,3,H,W] in 0..1
    rgb_cur: torch.Tensor
    sparse_prev: torch.Tensor  # [B,1,H,W] metres, 0 = missing
    sparse_cur: torch.Tensor
    k: torch.Tensor  # [B,3,3] intrinsics at H×W


def photometric_loss(
    pair: PairInputs,
    depth_prev: torch.Tensor,
    depth_cur: torch.Tensor,
    prev_from_cur: torch.Tensor,
    masks: list[torch.Tensor] | None = None,
) -> torch.Tensor:
    """Σ_s 1/(2s)·(masked L1 of both warp directions); masks[s] is [B,2,h_s,w_s] in 0..1
    (channel 0 weights the synthesised current view, channel 1 the previous one)."""
    cur_from_prev = invert_rigid(prev_from_cur)
    h, w = pair.rgb_cur.shape[-2:]
    total = depth_cur.sum() * 0.0
    for s in range(SCALES):
        img_prev, img_cur = _pyramid(pair.rgb_prev, s), _pyramid(pair.rgb_cur, s)
        d_prev, d_cur = _pyramid(depth_prev, s), _pyramid(depth_cur, s)
        hs, ws = img_cur.shape[-2:]
        k = scale_intrinsics(pair.k, ws / w, hs / h)
        no_input_prev = (_subsample(pair.sparse_prev, s) <= 0).to(img_cur.dtype)
        no_input_cur = (_subsample(pair.sparse_cur, s) <= 0).to(img_cur.dtype)
        mask = masks[s] if masks is not None else None
        synth_cur, valid_cur = inverse_warp(img_prev, d_cur, prev_from_cur, k)
        synth_prev, valid_prev = inverse_warp(img_cur, d_prev, cur_from_prev, k)
        weight_cur = no_input_cur * valid_cur
        weight_prev = no_input_prev * valid_prev
        e_cur, e_prev = _mask_at(mask, hs, ws, 0), _mask_at(mask, hs, ws, 1)
        if e_cur is not None and e_prev is not None:
            weight_cur, weight_prev = weight_cur * e_cur, weight_prev * e_prev
        scale = 1.0 / (2.0 * (s + 1))
        total = total + scale * (_weighted_l1(synth_cur, img_cur, weight_cur) + _weighted_l1(synth_prev, img_prev, weight_prev))
    return total


def smoothness_loss(depths: list[torch.Tensor]) -> torch.Tensor:
    total = depths[0].sum() * 0.0
    for d in depths:
        for s in range(SCALES):
            total = total + second_order_smoothness(_pyramid(d, s)) / (2.0 * (s + 1))
    return total / len(depths)


def mask_regularisation(masks: list[torch.Tensor]) -> torch.Tensor:
    total = masks[0].sum() * 0.0
    for m in masks:
        total = total + F.binary_cross_entropy(m.clamp(1e-6, 1 - 1e-6), torch.ones_like(m))
    return total


def total_loss(
    pair: PairInputs,
    depth_prev: torch.Tensor,
    depth_cur: torch.Tensor,
    gt_prev: torch.Tensor,
    gt_cur: torch.Tensor,
    prev_from_cur: torch.Tensor,
    masks: list[torch.Tensor],
    weights: dict[str, float] = WEIGHTS,
) -> tuple[torch.Tensor, dict[str, float]]:
    """The weighted sum and each term (for logging)."""
    terms = {
        "supervised": 0.5 * (supervised_loss(depth_prev, gt_prev) + supervised_loss(depth_cur, gt_cur)),
        "relative": 0.5 * (relative_loss(depth_prev, gt_prev) + relative_loss(depth_cur, gt_cur)),
        "vs_fill": 0.5 * (fill_ratio_loss(depth_prev, gt_prev, pair.sparse_prev) + fill_ratio_loss(depth_cur, gt_cur, pair.sparse_cur)),
        "gradient": 0.5 * (gradient_loss(depth_prev, gt_prev) + gradient_loss(depth_cur, gt_cur)),
        "photometric": photometric_loss(pair, depth_prev, depth_cur, prev_from_cur, masks),
        "smoothness": smoothness_loss([depth_prev, depth_cur]),
        "mask": mask_regularisation(masks),
    }
    loss = sum(weights[k] * v for k, v in terms.items())
    return loss, {k: float(v.detach()) for k, v in terms.items()}
