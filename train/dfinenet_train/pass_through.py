"""Accurate samples passed through at sensor resolution: the runtime's rule after the depth
graph (docs/design.md §4, "Samples at sensor resolution"; `runtime/src/sample_pass_through.rs`),
for Python's own evaluation (`dfinenet_train.evaluate`).

The net's depth enlarged to the sensor's size gets each sample's residual spread to its
neighbours by a normalised 9×9 binomial filter (edges replicated), and the samples themselves
written through, scaled by a gain: 1 when the median relative residual |sample / depth − 1|
is at most GATE_FULL and the samples cover at most DENSE_FULL of the pixels, falling to 0 at
GATE_NONE or DENSE_NONE. Dense input, whose samples are not written through, gets the spread
residual alone, by the averaged gain: AVERAGED_FULL … AVERAGED_NONE on the same median, times
the density gate's complement. The median is read off the same histogram as the runtime's
(200 bins below GATE_NONE, the upper edge of the median's bin), so both give the same gains.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

GATE_FULL, GATE_NONE = 0.02, 0.05
DENSE_FULL, DENSE_NONE = 0.25, 0.5
AVERAGED_FULL, AVERAGED_NONE = 0.01, 0.02
SPREAD_EPS = 0.02
BINS = 200
MIN_DEPTH_M = 0.05
TAPS = np.array([1, 8, 28, 56, 70, 56, 28, 8, 1], np.float32) / 256


def gains(depth: np.ndarray, sparse: np.ndarray) -> tuple[float, float, float]:
    """(gain, averaged gain, median relative residual) for `depth` and the sensor-resolution
    `sparse` (metres, 0 / NaN / negative = no sample)."""
    valid = np.isfinite(sparse) & (sparse > 0)
    n = int(valid.sum())
    if n == 0:
        return 0.0, 0.0, float("inf")
    rel = np.abs(sparse[valid] / np.fmax(depth[valid], MIN_DEPTH_M) - 1.0)  # fmax: NaN depth → the floor, as the runtime's max
    width = np.float32(GATE_NONE / BINS)
    bins = np.where(rel < GATE_NONE, np.minimum((rel / width).astype(np.int64), BINS - 1), BINS)
    counts = np.bincount(bins, minlength=BINS + 1)
    b = int(np.searchsorted(np.cumsum(counts), (n + 1) // 2))
    median = float((b + 1) * width) if b < BINS else float("inf")
    agreement = min(1.0, max(0.0, (GATE_NONE - median) / (GATE_NONE - GATE_FULL)))
    density = n / sparse.size
    sparseness = min(1.0, max(0.0, (DENSE_NONE - density) / (DENSE_NONE - DENSE_FULL)))
    averaged = min(1.0, max(0.0, (AVERAGED_NONE - median) / (AVERAGED_NONE - AVERAGED_FULL)))
    return agreement * sparseness, averaged * (1.0 - sparseness), median


def apply(depth: np.ndarray, sparse: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The corrected depth (float32, `depth`'s shape), the gain and the averaged gain used."""
    depth = depth.astype(np.float32)
    g, a, _ = gains(depth, sparse)
    if g == 0.0 and a == 0.0:
        return depth, 0.0, 0.0
    valid = np.isfinite(sparse) & (sparse > 0)
    s = np.where(valid, sparse, 0).astype(np.float32)
    residual = np.where(valid, s - depth, 0).astype(np.float32)
    weight = valid.astype(np.float32)

    def blur(x):
        x = ndimage.convolve1d(x, TAPS, axis=1, mode="nearest")
        return ndimage.convolve1d(x, TAPS, axis=0, mode="nearest")

    numerator, denominator = blur(residual), blur(weight) + SPREAD_EPS
    spread = depth + (g + a) * numerator / denominator
    at_samples = depth + g * (s - depth) + a * numerator / denominator if a > 0.0 else depth + g * (s - depth)
    return np.where(valid, at_samples, spread).astype(np.float32), g, a
