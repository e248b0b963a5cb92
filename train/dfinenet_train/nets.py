"""The two configurations of DFineNet's depth and pose networks.

Both take the contract's inputs and give its outputs (docs/design.md §4): depth net (rgb
normalised (x−0.5)/0.5, sparse = metres × input_scale) → depth in metres; pose net (current |
previous image, 6 channels) → [tx,ty,tz,rx,ry,rz] T_prev←cur, plus explainability masks at 4
scales for training only (2 channels: one per warp direction).

Depth is pass-through by construction (contract version 2): the graph first fills its own
sparse input classically (``fill.pull_push``), the net sees that fill and predicts, per pixel
of the depth resolution, a log-correction δ of it and a confidence c in the pixel's own input
sample; depth = c·sample + (1 − c)·fill·exp(δ) where a sample exists, fill·exp(δ) elsewhere.
A net whose prediction layer is zero outputs the fill exactly (a test), so training starts
from interpolation and only has to learn where RGB says it is wrong (edges, surfaces between
samples, noisy samples to distrust).

- ``realtime``: re-architected for tract on 2 cores (measured with the runtime, see
  benches/): strided stems (RGB; fill + validity), a slim encoder to 1/16, a decoder of 1×1
  conv → nearest ×2 → add skip → 3×3 (tract's bilinear Resize cost 8 ms of a 33 ms frame),
  the prediction at 1/2 resolution as 2×2 sub-pixels, DepthToSpace to full resolution (no
  high-resolution thin convolution); pose: six stride-2 3×3 convs at half the depth resolution.
  BatchNorm follows every conv and is folded into it at export.
- ``realtime-lean``: ``realtime`` without its one 3×3 convolution at 1/2 resolution (``ref0``:
  a third of the depth graph's time in tract, graph-shape rule 3 of the model card); the
  prediction reads the 1/4 decoder's features, upsampled and added to the stems'. Its other
  layers have ``realtime``'s names and shapes, so it fine-tunes from a ``realtime`` export.
  Measured worse than ``realtime`` after such a fine-tune (model card, graph-shape rules), so
  not shipped.
- ``realtime-smooth``: ``realtime`` with a second classical fill in the graph, the 15×15 mean
  of the samples (``fill.smooth_fill``), and a third prediction β that blends the correction's
  base from the pull-push fill towards it: base = fill + β·(smooth − fill). Pull-push passes
  every noisy sample on to its neighbourhood; the mean does not. β = 0 at initialisation, so
  the zero-prediction net is still the pull-push fill, and it fine-tunes from ``realtime``
  (its prediction layer's first two maps copied, β fresh).
- ``realtime-gain``: ``realtime-smooth`` followed by the sample gain (``fill.sample_gain``):
  where the image's samples agree with each other (their residuals against the net's depth
  scatter by a few per cent at most: accurate input), the depth is corrected by the mean
  relative residual of the samples around each pixel; under noisy input it is left as it is. No weights of its own: it loads a ``realtime-smooth``
  graph as it is.
- ``paper``: Ma et al.'s depth completion net (separate RGB and sparse first convolutions,
  ResNet-34 encoder without stem downsampling, transposed-convolution decoder with skips)
  ending in the same pass-through prediction, and SfMLearner's PoseExpNet. No pretrained
  weights (nothing is downloaded).
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from .fill import pull_push, sample_gain, smooth_fill

DEPTH_FLOOR_M = 0.05
MAX_LOG_CORRECTION = 4.0  # fill·e^±4: a factor 55 either way, and never inf
POSE_SCALE = 0.01  # SfMLearner: small initial motions


def conv_bn_relu(cin: int, cout: int, k: int = 3, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, stride, k // 2, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class PassThrough(nn.Module):
    """Prediction layer → depth in metres: δ and c from features at 1/`up` resolution, as
    up×up sub-pixels (DepthToSpace), applied to the fill and the input samples. With
    `blend`, a third map β ∈ [0, 1] moves the base of the correction from the pull-push fill
    towards the smooth fill: base = fill + β·(smooth − fill), β = 0 at initialisation."""

    def __init__(self, cin: int, up: int, blend: bool = False):
        super().__init__()
        self.up = up
        self.pred = nn.Conv2d(cin, (3 if blend else 2) * up * up, 1)
        nn.init.zeros_(self.pred.weight)  # zero correction: the net starts as the fill
        nn.init.zeros_(self.pred.bias)

    def forward(
        self, feats: torch.Tensor, sample_m: torch.Tensor, fill_m: torch.Tensor, smooth_m: torch.Tensor | None = None
    ) -> torch.Tensor:
        x = self.pred(feats)
        if self.up > 1:
            x = F.pixel_shuffle(x, self.up)
        if smooth_m is not None and x.shape[1] > 2:
            # not a sigmoid: β is exactly 0 at a zero prediction (the fill, a test). Not a
            # clamp or ReLU either: their gradient at 0 is 0, so β would never leave it;
            # (x + |x|)/2 is a ReLU whose gradient at 0 is ½
            b = x[:, 2:3]
            fill_m = fill_m + ((b + b.abs()) * 0.5).clamp(max=1.0) * (smooth_m - fill_m)
        delta = x[:, 0:1].clamp(-MAX_LOG_CORRECTION, MAX_LOG_CORRECTION)
        confidence = torch.sigmoid(x[:, 1:2]) * (sample_m > 0).to(x.dtype)
        depth = confidence * sample_m + (1.0 - confidence) * (fill_m * torch.exp(delta))
        return depth.clamp(min=DEPTH_FLOOR_M)


class SparseInput(nn.Module):
    """The graph's own view of `sparse`: samples and their fill in metres, and the stem
    input — fill in input units, validity, and each sample's relative deviation from the
    4×4-block mean of the fill around it. The deviation is what tells accurate input (≈ 0)
    from noisy input (the paper protocol's ≈ ±0.5), so the net can trust the one and smooth
    the other."""

    STEM_CHANNELS = 3

    def __init__(self, input_scale: float):
        super().__init__()
        self.input_scale = input_scale

    def forward(self, sparse: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        fill = pull_push(sparse)
        valid = (sparse > 0).to(sparse.dtype)
        block = F.interpolate(F.avg_pool2d(fill, 4), scale_factor=4.0, mode="nearest")
        deviation = (valid * (sparse - block) / block.clamp(min=1e-6)).clamp(-2.0, 2.0)
        return sparse / self.input_scale, fill / self.input_scale, torch.cat([fill, valid, deviation], 1)


def pose_head(cin: int) -> nn.Conv2d:
    """1×1 conv to [tx,ty,tz,rx,ry,rz], initialised near zero motion (SfMLearner)."""
    head = nn.Conv2d(cin, 6, 1)
    nn.init.normal_(head.weight, 0.0, 1e-3)
    nn.init.zeros_(head.bias)
    return head


def encode_pose(encoder: nn.ModuleList, head: nn.Conv2d, frames: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """Runs a pose encoder; returns the scaled pose 6-vector and every encoder feature map."""
    feats, x = [], frames
    for layer in encoder:
        x = layer(x)
        feats.append(x)
    return head(x).mean((2, 3)) * POSE_SCALE, feats


def up_to(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """Nearest upsampling to `like`'s size (×2 when the sizes are even; any size works)."""
    return F.interpolate(x, size=like.shape[-2:], mode="nearest")


class RealtimeDepthNet(nn.Module):
    def __init__(self, input_scale: float, width: float = 1.0, half_res_refine: bool = True, smooth_fill: bool = False, gain: bool = False):
        super().__init__()
        self.sparse_input = SparseInput(input_scale)
        c = [max(8, int(round(v * width))) for v in (16, 24, 32, 48, 64)]
        c0 = c[0] + c[0] // 2
        self.rgb_stem = conv_bn_relu(3, c[0], 3, 2)  # 1/2, separate first convs (Ma et al.)
        self.sparse_stem = conv_bn_relu(SparseInput.STEM_CHANNELS, c[0] // 2, 3, 2)
        self.enc1 = conv_bn_relu(c0, c[1], 3, 2)  # 1/4
        self.enc2 = nn.Sequential(conv_bn_relu(c[1], c[2], 3, 2), conv_bn_relu(c[2], c[2]))  # 1/8
        self.enc3 = nn.Sequential(conv_bn_relu(c[2], c[4], 3, 2), conv_bn_relu(c[4], c[4]))  # 1/16
        self.lat3 = nn.Conv2d(c[4], c[2], 1)
        self.ref2 = conv_bn_relu(c[2], c[2])
        self.lat2 = nn.Conv2d(c[2], c[1], 1)
        self.ref1 = conv_bn_relu(c[1], c[1])
        self.lat1 = nn.Conv2d(c[1], c0, 1)
        self.ref0 = conv_bn_relu(c0, c0) if half_res_refine else nn.Identity()
        self.head = PassThrough(c0, up=2, blend=smooth_fill)
        self.use_smooth_fill = smooth_fill
        self.use_sample_gain = gain

    def forward(self, rgb: torch.Tensor, sparse: torch.Tensor) -> torch.Tensor:
        sample_m, fill_m, stem_in = self.sparse_input(sparse)
        smooth_m = smooth_fill(sample_m, fill_m) if self.use_smooth_fill else None
        x = torch.cat([self.rgb_stem(rgb), self.sparse_stem(stem_in)], 1)
        e1 = self.enc1(x)
        e2 = self.enc2(e1)
        e3 = self.enc3(e2)
        d2 = self.ref2(F.relu(up_to(self.lat3(e3), e2) + e2))
        d1 = self.ref1(F.relu(up_to(self.lat2(d2), e1) + e1))
        d0 = self.ref0(F.relu(up_to(self.lat1(d1), x) + x))
        depth = self.head(d0, sample_m, fill_m, smooth_m)
        return sample_gain(depth, sample_m).clamp(min=DEPTH_FLOOR_M) if self.use_sample_gain else depth


class MaskDecoder(nn.Module):
    """Explainability masks (SfMLearner) from encoder features, finest first, 2 channels each."""

    def __init__(self, chans: list[int], out_chans: int = 2):
        super().__init__()
        # chans: encoder widths from fine to coarse, one per mask scale
        self.lat = nn.ModuleList(nn.Conv2d(chans[i + 1], chans[i], 1) for i in range(len(chans) - 1))
        self.ref = nn.ModuleList(conv_bn_relu(ch, ch) for ch in chans[:-1])
        self.pred = nn.ModuleList(nn.Conv2d(ch, out_chans, 3, 1, 1) for ch in chans)

    def forward(self, feats: list[torch.Tensor]) -> list[torch.Tensor]:
        x = feats[-1]
        masks = [torch.sigmoid(self.pred[-1](x))]
        for i in range(len(feats) - 2, -1, -1):
            up = F.interpolate(self.lat[i](x), size=feats[i].shape[-2:], mode="nearest")
            x = self.ref[i](F.relu(up + feats[i]))
            masks.insert(0, torch.sigmoid(self.pred[i](x)))
        return masks


class RealtimePoseNet(nn.Module):
    def __init__(self, width: float = 1.0, with_mask: bool = True):
        super().__init__()
        c = [max(8, int(round(v * width))) for v in (16, 32, 48, 64, 96, 128)]
        layers, cin = [], 6
        for cout in c:
            layers.append(conv_bn_relu(cin, cout, 3, 2))
            cin = cout
        self.encoder = nn.ModuleList(layers)
        self.pose = pose_head(c[-1])
        # masks at 1/2, 1/4, 1/8, 1/16 of the pose input = 1/4 … 1/32 of the depth resolution;
        # the photometric loss upsamples each to its scale
        self.mask = MaskDecoder(c[:4]) if with_mask else None
        self.export_pose_only = False

    def forward(self, frames: torch.Tensor):
        pose, feats = encode_pose(self.encoder, self.pose, frames)
        if self.export_pose_only or self.mask is None:
            return pose
        return pose, self.mask(feats[:4])


# ---- paper configuration ----------------------------------------------------------------


class BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.bn2(self.conv2(F.relu(self.bn1(self.conv1(x)))))
        return F.relu(y + (x if self.down is None else self.down(x)))


def resnet_layer(cin: int, cout: int, blocks: int, stride: int) -> nn.Sequential:
    return nn.Sequential(BasicBlock(cin, cout, stride), *(BasicBlock(cout, cout, 1) for _ in range(blocks - 1)))


def convt_bn_relu(cin: int, cout: int, stride: int = 2) -> nn.Sequential:
    return nn.Sequential(
        nn.ConvTranspose2d(cin, cout, 3, stride, 1, output_padding=stride - 1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


def _crop_cat(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return torch.cat([a[..., : b.shape[-2], : b.shape[-1]], b], 1)


class PaperDepthNet(nn.Module):
    """Ma et al. (2019) self-supervised sparse-to-dense net, ResNet-34, input at full resolution."""

    def __init__(self, input_scale: float):
        super().__init__()
        self.sparse_input = SparseInput(input_scale)
        self.conv1_d = conv_bn_relu(SparseInput.STEM_CHANNELS, 16)
        self.conv1_img = conv_bn_relu(3, 48)
        self.conv2 = resnet_layer(64, 64, 3, 1)  # ResNet-34 layer1, no stem downsampling
        self.conv3 = resnet_layer(64, 128, 4, 2)
        self.conv4 = resnet_layer(128, 256, 6, 2)
        self.conv5 = resnet_layer(256, 512, 3, 2)
        self.conv6 = conv_bn_relu(512, 512, 3, 2)
        self.convt5 = convt_bn_relu(512, 256)
        self.convt4 = convt_bn_relu(768, 128)
        self.convt3 = convt_bn_relu(384, 64)
        self.convt2 = convt_bn_relu(192, 64)
        self.convt1 = convt_bn_relu(128, 64, stride=1)
        self.head = PassThrough(128, up=1)

    def forward(self, rgb: torch.Tensor, sparse: torch.Tensor) -> torch.Tensor:
        sample_m, fill_m, stem_in = self.sparse_input(sparse)
        c1 = torch.cat([self.conv1_d(stem_in), self.conv1_img(rgb)], 1)
        c2 = self.conv2(c1)
        c3 = self.conv3(c2)
        c4 = self.conv4(c3)
        c5 = self.conv5(c4)
        c6 = self.conv6(c5)
        y = _crop_cat(self.convt5(c6), c5)
        y = _crop_cat(self.convt4(y), c4)
        y = _crop_cat(self.convt3(y), c3)
        y = _crop_cat(self.convt2(y), c2)
        y = _crop_cat(self.convt1(y), c1)
        return self.head(y, sample_m, fill_m)


class PoseExpNet(nn.Module):
    """SfMLearner's PoseExpNet for one source image, with a 2-channel explainability mask."""

    def __init__(self, with_mask: bool = True):
        super().__init__()
        chans = [16, 32, 64, 128, 256, 256, 256]
        ks = [7, 5, 3, 3, 3, 3, 3]
        layers, cin = [], 6
        for cout, k in zip(chans, ks):
            layers.append(nn.Sequential(nn.Conv2d(cin, cout, k, 2, k // 2), nn.ReLU(inplace=True)))
            cin = cout
        self.encoder = nn.ModuleList(layers)
        self.pose = pose_head(256)
        self.with_mask = with_mask
        if with_mask:
            up = [256, 128, 64, 32, 16]
            self.upconv = nn.ModuleList()
            cin = 256
            for cout in up:
                self.upconv.append(nn.Sequential(nn.ConvTranspose2d(cin, cout, 4, 2, 1), nn.ReLU(inplace=True)))
                cin = cout
            self.pred = nn.ModuleList(nn.Conv2d(ch, 2, 3, 1, 1) for ch in (16, 32, 64, 128))
        self.export_pose_only = False

    def forward(self, frames: torch.Tensor):
        pose, feats = encode_pose(self.encoder, self.pose, frames)
        if self.export_pose_only or not self.with_mask:
            return pose
        y, outs = feats[4], []
        for i, up in enumerate(self.upconv):
            y = up(y)
            skip = feats[3 - i] if 3 - i >= 0 else None
            if skip is not None:
                y = y[..., : skip.shape[-2], : skip.shape[-1]]
            if i >= 1:
                outs.append(torch.sigmoid(self.pred[4 - i](y)))
        return pose, outs[::-1]  # 1/2 … 1/16 of the pose input, finest first


def build(config: str, input_scale: float, with_mask: bool = True) -> tuple[nn.Module, nn.Module]:
    """(depth net, pose net) of a named configuration."""
    if config == "realtime":
        return RealtimeDepthNet(input_scale), RealtimePoseNet(with_mask=with_mask)
    if config == "realtime-lean":
        return RealtimeDepthNet(input_scale, half_res_refine=False), RealtimePoseNet(with_mask=with_mask)
    if config == "realtime-smooth":
        return RealtimeDepthNet(input_scale, smooth_fill=True), RealtimePoseNet(with_mask=with_mask)
    if config == "realtime-gain":
        return RealtimeDepthNet(input_scale, smooth_fill=True, gain=True), RealtimePoseNet(with_mask=with_mask)
    if config == "paper":
        return PaperDepthNet(input_scale), PoseExpNet(with_mask=with_mask)
    raise ValueError(f"unknown config '{config}' (expected one of {', '.join(RESOLUTIONS)})")


# Resolution of each configuration: (depth H, W), (pose h, w).
RESOLUTIONS = {
    "realtime": ((240, 320), (120, 160)),
    "realtime-lean": ((240, 320), (120, 160)),
    "realtime-smooth": ((240, 320), (120, 160)),
    "realtime-gain": ((240, 320), (120, 160)),
    "paper": ((480, 640), (240, 320)),
}
