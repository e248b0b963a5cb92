"""Accurate samples passed through at sensor resolution: the runtime's rule after the depth
graph (docs/design.md §4, "Samples at sensor resolution"; `runtime/src/sample_pass_through.rs`),
for Python's own evaluation (`dfinenet_train.evaluate`).

The net's depth enlarged to the sensor's size gets each sample's residual spread to its
neighbours by a normalised 9×9 binomial filter (edges replicated), and the samples themselves
written through, scaled by a gain: 1 when the median relative residual |sample / depth − 1|
is at most GATE_FULL and the samples cover at most DENSE_FULL of the pixels, falling to 0 at
GATE_NONE or DENSE_NONE. Dense input, whose samples are not written through, gets the spread
residual alone, by the averaged gain: AVERAGED_FULL … AVERAGED_NONE on the same median, times
the density gate's complement. Input denser than HOLE_DENSE_NONE (stereo, ToF) then has each
pixel HOLE_START … HOLE_FULL pixels from any sample blended towards its nearest sample's value,
back towards the net from HOLE_FADE to REACH pixels, by the residual gate times the hole
density gate (HOLE_DENSE_NONE … HOLE_DENSE_FULL); near-full input (EDGE_DENSE_NONE …
EDGE_DENSE_FULL), whose holes are edge dropouts, has the pixels next to a sample take its value
too. The median is read off the same histogram as
the runtime's (200 bins below GATE_NONE, the upper edge of the median's bin), and the nearest
sample breaks ties as the runtime's map does (`runtime/src/nearest_sample.rs`: the sample above,
then the smaller |dx|, then the left), so both give the same answer.

Where the samples are passed through (gain > 0) and the frame's image is given, pixels at a
depth step are then blended towards the colour-weighted mean of their 9×9 window's samples, as
far as the frame's own samples show colour edges to be its depth edges (`colour_edges`; the
runtime's `runtime/src/colour_edges.rs`).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

GATE_FULL, GATE_NONE = 0.02, 0.05
DENSE_FULL, DENSE_NONE = 0.25, 0.5
AVERAGED_FULL, AVERAGED_NONE = 0.01, 0.02
HOLE_DENSE_NONE, HOLE_DENSE_FULL = 0.08, 0.16
EDGE_DENSE_NONE, EDGE_DENSE_FULL = 0.75, 0.85
HOLE_START, HOLE_FULL, HOLE_FADE, REACH = 2.0, 6.0, 8.0, 16
SPREAD_EPS = 0.02
BINS = 200
MIN_DEPTH_M = 0.05
TAPS = np.array([1, 8, 28, 56, 70, 56, 28, 8, 1], np.float32) / 256
STEP_START, STEP_FULL = 0.05, 0.15
COLOUR_SIGMA = 10.0
AGREEMENT_FULL, AGREEMENT_NONE = 0.6, 0.9
CHECK_EVERY = 4
MIN_WEIGHT = 1e-6
RADIUS = 4
COLOUR_TABLE_LEN = 4096  # colour weights exp(−d / 2σ²) tabled over the integer squared RGB distance d


def gains(depth: np.ndarray, sparse: np.ndarray) -> tuple[float, float, float, float]:
    """(gain, averaged gain, hole gain, median relative residual) for `depth` and the
    sensor-resolution `sparse` (metres, 0 / NaN / negative = no sample)."""
    valid = np.isfinite(sparse) & (sparse > 0)
    n = int(valid.sum())
    if n == 0:
        return 0.0, 0.0, 0.0, float("inf")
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
    holes = min(1.0, max(0.0, (density - HOLE_DENSE_NONE) / (HOLE_DENSE_FULL - HOLE_DENSE_NONE)))
    return agreement * sparseness, averaged * (1.0 - sparseness), agreement * holes, median


def _shifted(a: np.ndarray, fill, dy: int = 0, dx: int = 0) -> np.ndarray:
    """`out[y, x] = a[y + dy, x + dx]`, `fill` outside the image."""
    h, w = a.shape[:2]
    out = np.full_like(a, fill)
    out[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)] = a[max(0, dy):h - max(0, -dy), max(0, dx):w - max(0, -dx)]
    return out


def nearest_sample(sparse: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel's squared distance (float32, inf where none lies within REACH pixels in
    either direction) to its nearest valid sample of `sparse`, and that sample's value: per
    column the nearest sample at most REACH rows away (the one above on a tie), then per row the
    least dx² + dy² at most REACH columns away (dx tried as 0, −1, +1, −2, … the first least
    wins), as the runtime's map."""
    valid = np.isfinite(sparse) & (sparse > 0)
    values = np.where(valid, sparse, 0).astype(np.float32)
    order = [0] + [d for k in range(1, REACH + 1) for d in (-k, k)]
    column_d2 = np.full(sparse.shape, np.inf, np.float32)
    column_values = np.zeros(sparse.shape, np.float32)
    for dy in order:
        take = _shifted(valid, False, dy=dy) & np.isinf(column_d2)
        column_d2[take] = dy * dy
        column_values[take] = _shifted(values, 0, dy=dy)[take]
    d2, nearest = column_d2.copy(), column_values.copy()
    for dx in order[1:]:
        candidate = _shifted(column_d2, np.inf, dx=dx) + np.float32(dx * dx)
        take = candidate < d2
        d2[take] = candidate[take]
        nearest[take] = _shifted(column_values, 0, dx=dx)[take]
    return d2, nearest


def colour_edges(depth: np.ndarray, sparse: np.ndarray, rgb: np.ndarray, gain: float) -> tuple[np.ndarray, float]:
    """`depth` (the pass-through's output) blended at depth steps towards the colour-weighted
    samples of each pixel's 9×9 window (`rgb`: H×W×3 uint8, registered to `sparse`), by
    `gain` × the colour gain × the step's ramp; returns it and the colour gain (0: unchanged).
    The colour gain comes from predicting every CHECK_EVERY-th row's samples inside a step from
    the other samples of their window, with colour weights and with the spatial taps alone."""
    h, w = depth.shape
    if gain <= 0.0 or rgb.shape[:2] != (h, w):
        return depth, 0.0
    valid = np.isfinite(sparse) & (sparse > 0)
    s = np.where(valid, sparse, 0).astype(np.float32)
    colours = rgb.astype(np.int64)
    inverse = np.float32(-0.5) / (np.float32(COLOUR_SIGMA) * np.float32(COLOUR_SIGMA))
    table = np.exp(np.arange(COLOUR_TABLE_LEN, dtype=np.float32) * inverse)
    high = np.zeros_like(s)
    low = np.full_like(s, np.inf)
    colour_sum, colour_weight, spatial_sum, spatial_weight = (np.zeros_like(s) for _ in range(4))
    loo = [np.zeros_like(s) for _ in range(4)]  # the same sums without the pixel's own sample
    for dy in range(-RADIUS, RADIUS + 1):
        for dx in range(-RADIUS, RADIUS + 1):
            shifted = _shifted(s, np.float32(0), dy=dy, dx=dx)
            has = shifted > 0
            high = np.where(has, np.maximum(high, shifted), high)
            low = np.where(has, np.minimum(low, shifted), low)
            distance = ((_shifted(colours, 0, dy=dy, dx=dx) - colours) ** 2).sum(-1)
            spatial = np.where(has, TAPS[dy + RADIUS] * TAPS[dx + RADIUS], np.float32(0))
            weight = spatial * np.where(distance < COLOUR_TABLE_LEN, table[np.minimum(distance, COLOUR_TABLE_LEN - 1)], np.float32(0))
            terms = (weight * shifted, weight, spatial * shifted, spatial)
            for total, term in zip((colour_sum, colour_weight, spatial_sum, spatial_weight), terms):
                total += term
            if (dy, dx) != (0, 0):
                for total, term in zip(loo, terms):
                    total += term
    step = (high / low - 1).astype(np.float32)  # no sample in the window: 0 / ∞ − 1 = −1, as the runtime
    checked = valid & (step > STEP_START) & (loo[1] > MIN_WEIGHT) & (loo[3] > 0)
    checked[np.arange(h) % CHECK_EVERY != 0] = False
    spatial_error = np.abs(loo[2][checked] / loo[3][checked] - s[checked]).astype(np.float64).sum()
    if spatial_error <= 0:
        return depth, 0.0
    colour_error = np.abs(loo[0][checked] / loo[1][checked] - s[checked]).astype(np.float64).sum()
    ratio = np.float32(colour_error / spatial_error)
    full, none = np.float32(AGREEMENT_FULL), np.float32(AGREEMENT_NONE)
    colour_gain = np.float32(np.clip((none - ratio) / (none - full), 0, 1))
    if colour_gain == 0.0:
        return depth, 0.0
    start = np.float32(STEP_START)
    ramp = np.clip((step - start) / (np.float32(STEP_FULL) - start), 0, 1)
    blend = ~valid & (ramp > 0) & (colour_weight > MIN_WEIGHT)
    guided = colour_sum / np.where(blend, colour_weight, 1)
    out = depth.copy()
    out[blend] += ((np.float32(gain) * colour_gain) * ramp[blend]) * (guided[blend] - depth[blend])
    return out, float(colour_gain)


def apply(depth: np.ndarray, sparse: np.ndarray, rgb: np.ndarray | None = None) -> tuple[np.ndarray, float, float, float]:
    """The corrected depth (float32, `depth`'s shape) and the gain, averaged gain and hole
    gain used; with the frame's image `rgb` (H×W×3 uint8), depth edges from colour too."""
    depth = depth.astype(np.float32)
    g, a, holes, _ = gains(depth, sparse)
    if g == 0.0 and a == 0.0 and holes == 0.0:
        return depth, 0.0, 0.0, 0.0
    valid = np.isfinite(sparse) & (sparse > 0)
    s = np.where(valid, sparse, 0).astype(np.float32)
    residual = np.where(valid, s - depth, 0).astype(np.float32)
    weight = valid.astype(np.float32)

    def blur(x):
        x = ndimage.convolve1d(x, TAPS, axis=1, mode="nearest")
        return ndimage.convolve1d(x, TAPS, axis=0, mode="nearest")

    out = depth
    if g > 0.0 or a > 0.0:
        numerator, denominator = blur(residual), blur(weight) + SPREAD_EPS
        spread = depth + (g + a) * numerator / denominator
        at_samples = depth + g * (s - depth) + a * numerator / denominator if a > 0.0 else depth + g * (s - depth)
        out = np.where(valid, at_samples, spread).astype(np.float32)
        out = np.where(out < np.float32(MIN_DEPTH_M), np.float32(MIN_DEPTH_M), out)  # the graph's floor; NaN stays
    if holes > 0.0:
        d2, nearest = nearest_sample(sparse)
        distance = np.sqrt(d2)
        density = np.float32(valid.sum()) / np.float32(valid.size)
        edges = np.clip((density - np.float32(EDGE_DENSE_NONE)) / (np.float32(EDGE_DENSE_FULL) - np.float32(EDGE_DENSE_NONE)), 0, 1)
        near = np.clip((distance - np.float32(HOLE_START)) / np.float32(HOLE_FULL - HOLE_START), 0, 1)
        weight = np.maximum(near, np.float32(edges) * np.minimum(distance, np.float32(1))) * np.clip(
            (np.float32(REACH) - distance) / np.float32(REACH - HOLE_FADE), 0, 1
        )
        out = np.where(weight > 0, out + (np.float32(holes) * weight) * (nearest - out), out).astype(np.float32)
    if rgb is not None and g > 0.0:
        out = colour_edges(out, sparse, rgb, g)[0]
    return out, g, a, holes
