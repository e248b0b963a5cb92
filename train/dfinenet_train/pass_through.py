"""Accurate samples passed through at sensor resolution: the runtime's rule after the depth
graph (docs/design.md §4, "Samples at sensor resolution"; `runtime/src/sample_pass_through.rs`),
for Python's own evaluation (`dfinenet_train.evaluate`).

The net's depth enlarged to the sensor's size gets each sample's residual spread to its
neighbours, and the samples themselves written through, scaled by a gain. The spread works on
2×2 blocks of the sensor: each sample's residual and weight (¼ per pixel) splatted ¾ to its own
block and ¼ to the neighbour on its side, each way (the transpose of the enlargement below), a
[1, 14, 1] / 16 filter across blocks each way (edges replicated), their ratio with SPREAD_EPS
added to the filtered density, and that enlarged bilinearly by 2 (pixel 2i: ¾ of block i and ¼
of block i − 1; pixel 2i + 1: ¾ of block i and ¼ of block i + 1; clamped at the edges). The
gain is 1 when the median relative residual |sample / depth − 1|
is at most GATE_FULL and the samples cover at most DENSE_FULL of the pixels, falling to 0 at
GATE_NONE or DENSE_NONE. The median is read off the same histogram as the runtime's (200 bins
below GATE_NONE, the upper edge of the median's bin), so both give the same gain.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

GATE_FULL, GATE_NONE = 0.02, 0.05
DENSE_FULL, DENSE_NONE = 0.25, 0.5
SPREAD_EPS = 0.02
BINS = 200
MIN_DEPTH_M = 0.05
KERNEL = np.array([1, 14, 1], np.float32)


def gain(depth: np.ndarray, sparse: np.ndarray) -> tuple[float, float]:
    """(gain, median relative residual) for `depth` and the sensor-resolution `sparse` (metres,
    0 / NaN / negative = no sample)."""
    valid = np.isfinite(sparse) & (sparse > 0)
    n = int(valid.sum())
    if n == 0:
        return 0.0, float("inf")
    rel = np.abs(sparse[valid] / np.fmax(depth[valid], MIN_DEPTH_M) - 1.0)  # fmax: NaN depth → the floor, as the runtime's max
    width = np.float32(GATE_NONE / BINS)
    bins = np.where(rel < GATE_NONE, np.minimum((rel / width).astype(np.int64), BINS - 1), BINS)
    counts = np.bincount(bins, minlength=BINS + 1)
    b = int(np.searchsorted(np.cumsum(counts), (n + 1) // 2))
    median = float((b + 1) * width) if b < BINS else float("inf")
    agreement = min(1.0, max(0.0, (GATE_NONE - median) / (GATE_NONE - GATE_FULL)))
    density = n / sparse.size
    sparseness = min(1.0, max(0.0, (DENSE_NONE - density) / (DENSE_NONE - DENSE_FULL)))
    return agreement * sparseness, median


def apply(depth: np.ndarray, sparse: np.ndarray) -> tuple[np.ndarray, float]:
    """The corrected depth (float32, `depth`'s shape) and the gain used."""
    depth = depth.astype(np.float32)
    g, _ = gain(depth, sparse)
    if g == 0.0:
        return depth, 0.0
    valid = np.isfinite(sparse) & (sparse > 0)
    s = np.where(valid, sparse, 0).astype(np.float32)
    h, w = depth.shape
    bh, bw = (h + 1) // 2, (w + 1) // 2

    def splat(x):
        return _splat(_splat(np.float32(0.25) * x, axis=1, n=bw), axis=0, n=bh)

    def blur(x):
        x = ndimage.convolve1d(x, KERNEL, axis=1, mode="nearest")
        return ndimage.convolve1d(x, KERNEL, axis=0, mode="nearest")

    residual = blur(splat(np.where(valid, s - depth, 0).astype(np.float32)))
    weight = blur(splat(valid.astype(np.float32)))
    correction = (np.float32(g) * residual / (weight + np.float32(256 * SPREAD_EPS))).astype(np.float32)
    enlarged = _enlarge(_enlarge(correction, axis=0)[:h], axis=1)[:, :w]
    return np.where(valid, depth + np.float32(g) * (s - depth), depth + enlarged).astype(np.float32), g


def _splat(x: np.ndarray, axis: int, n: int) -> np.ndarray:
    """`n` blocks along `axis` from pixels: pixel p gives ¾ to block p // 2 and ¼ to the block
    beside it on its side (p // 2 − 1 for an even p, p // 2 + 1 for an odd one; its own where
    that is outside)."""
    x = np.moveaxis(x, axis, 0)
    p = np.arange(x.shape[0])
    own = p // 2
    other = np.where(p % 2 == 0, own - 1, own + 1)
    other = np.where((other < 0) | (other >= n), own, other)
    out = np.zeros((n,) + x.shape[1:], np.float32)
    np.add.at(out, own, np.float32(0.75) * x)
    np.add.at(out, other, np.float32(0.25) * x)
    return np.moveaxis(out, 0, axis)


def _enlarge(x: np.ndarray, axis: int) -> np.ndarray:
    """Twice as many rows (axis 0) or columns (axis 1): index 2i is ¾ of i and ¼ of i − 1,
    2i + 1 is ¾ of i and ¼ of i + 1, clamped at the ends."""
    x = np.moveaxis(x, axis, 0)
    before = np.concatenate([x[:1], x[:-1]])
    after = np.concatenate([x[1:], x[-1:]])
    out = np.empty((2 * x.shape[0],) + x.shape[1:], np.float32)
    out[0::2] = np.float32(0.75) * x + np.float32(0.25) * before
    out[1::2] = np.float32(0.75) * x + np.float32(0.25) * after
    return np.moveaxis(out, 0, axis)
