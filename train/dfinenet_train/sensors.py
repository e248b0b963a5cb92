"""Depth sensor models applied on the fly to ground-truth depth (docs/design.md §6).

Each corrupts a dense ground truth at the sensor resolution — a real Kinect map as well as a
simulated one — with an explicit random generator, the way the sensor a user fits would:
- ``paper``: keep a random fraction (7 %) of valid pixels, add N(0, (f·D)²) with f = 0.5,
  drop samples that become ≤ 0; ``clean``: the same without noise;
- ``lidar16/32/64``: scanlines of constant elevation over the image, range noise 2 cm;
- ``tof``: dense, limited range, mixed pixels at depth edges removed, noise growing with D²,
  range quantisation (the simulator's ToF model, `sim/src/sensors.rs`);
- ``stereo``: disparity noise and quantisation (error ∝ D²), holes at depth edges
  (occlusion) and where the image has no texture, beyond the matcher's range;
- ``vio``: a few hundred points (150–1000) at image corners, as a visual-inertial odometry
  front end triangulates them, with 1–10 % depth noise;
- ``mix``: one of those per call (the paper protocol a quarter of the time), with random
  density and noise where the model has them, 0–3 % gross outliers in a third of the
  calls, and in a quarter of the calls of the denser sensors one to three wide holes
  (``wide_holes``: a white wall to stereo, a black or shiny surface to ToF and the
  Kinect) — robustness to the sensor actually fitted. Real stereo on TUM fr1_xyz leaves 18 %
  of the pixels more than 16 pixels from any sample; the simulated rooms' stereo a quarter
  of that.
The simulator's own stereo and ToF renderings come from a sequence's ``sparse_stereo`` /
``sparse_tof`` folders when present.
"""

from __future__ import annotations

import numpy as np

PAPER_KEEP, PAPER_NOISE = 0.07, 0.5


def paper(depth: np.ndarray, rng: np.random.Generator, keep: float = PAPER_KEEP, noise: float = PAPER_NOISE) -> np.ndarray:
    valid = np.flatnonzero(np.isfinite(depth.ravel()) & (depth.ravel() > 0))
    n = int(round(keep * valid.size))
    chosen = np.sort(rng.choice(valid, size=n, replace=False)) if n else valid[:0]
    out = np.zeros(depth.size, np.float32)
    d = depth.ravel()[chosen].astype(np.float64)
    noisy = d + noise * d * rng.standard_normal(d.size)
    keep_mask = noisy > 0
    out[chosen[keep_mask]] = noisy[keep_mask]
    return out.reshape(depth.shape)


LIDAR_ELEVATION_DEG = {16: (-15.0, 15.0), 32: (-30.67, 10.67), 64: (-24.9, 2.0)}


def lidar(depth: np.ndarray, k: np.ndarray, beams: int, rng: np.random.Generator) -> np.ndarray:
    h, w = depth.shape
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    lo, hi = LIDAR_ELEVATION_DEG.get(beams, LIDAR_ELEVATION_DEG[64])
    elev = np.radians(np.linspace(lo, hi, beams))
    step = np.radians(0.2)
    a0, a1 = np.arctan((0 - cx) / fx), np.arctan((w - 1 - cx) / fx)
    az = np.arange(np.ceil(a0 / step), np.floor(a1 / step) + 1) * step
    cols = np.round(fx * np.tan(az) + cx).astype(int)
    aa, ee = np.meshgrid(az, elev)
    cc = np.broadcast_to(cols, aa.shape)
    rows = np.round(cy - fy * np.tan(ee) / np.cos(aa)).astype(int)
    ok = (rows >= 0) & (rows < h) & (cc >= 0) & (cc < w)
    rows, cc, aa, ee = rows[ok], cc[ok], aa[ok], ee[ok]
    z = depth[rows, cc].astype(np.float64)
    hit = np.isfinite(z) & (z > 0)
    rows, cc, aa, ee, z = rows[hit], cc[hit], aa[hit], ee[hit], z[hit]
    proj = np.cos(aa) * np.cos(ee)
    rng_m = z / proj
    noisy = (rng_m + 0.02 * rng.standard_normal(z.size)) * proj
    good = (noisy > 0) & (rng_m < 120.0)
    out = np.zeros_like(depth, dtype=np.float32)
    out[rows[good], cc[good]] = noisy[good]
    return out


def _edges(depth: np.ndarray, rel: float = 0.05) -> np.ndarray:
    """Pixels with a 4-neighbour more than `rel`·D away in depth (or missing)."""
    z = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    e = np.zeros(z.shape, bool)
    for a, b, sl_a, sl_b in (
        (z[:, 1:], z[:, :-1], (slice(None), slice(1, None)), (slice(None), slice(None, -1))),
        (z[1:, :], z[:-1, :], (slice(1, None), slice(None)), (slice(None, -1), slice(None))),
    ):
        jump = np.abs(a - b) > rel * np.minimum(a, b)  # a missing neighbour counts as a jump
        e[sl_a] |= jump
        e[sl_b] |= jump
    return e


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    out = mask.copy()
    for _ in range(r):
        grown = out.copy()
        grown[1:, :] |= out[:-1, :]
        grown[:-1, :] |= out[1:, :]
        grown[:, 1:] |= out[:, :-1]
        grown[:, :-1] |= out[:, 1:]
        out = grown
    return out


def _gradient(grey: np.ndarray) -> np.ndarray:
    g = np.zeros_like(grey, dtype=np.float32)
    g[:, 1:-1] += np.abs(grey[:, 2:] - grey[:, :-2])
    g[1:-1, :] += np.abs(grey[2:, :] - grey[:-2, :])
    return g


def _grey_at(rgb: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray | None:
    """Grey image (0..255) at `shape` from an RGB [3,h,w] (u8 or 0..1) of an integer ratio."""
    if rgb is None:
        return None
    grey = rgb.astype(np.float32).mean(0)
    if grey.max() <= 1.0:
        grey = grey * 255.0
    fy, fx = shape[0] // grey.shape[0], shape[1] // grey.shape[1]
    if fy * grey.shape[0] != shape[0] or fx * grey.shape[1] != shape[1]:
        return None
    return np.repeat(np.repeat(grey, fy, 0), fx, 1)


def tof(depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    max_range = rng.uniform(4.0, 6.0)
    z = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    ok = (z > 0) & (z <= max_range) & ~_edges(depth) & (rng.random(z.shape, np.float32) > 0.01)
    noisy = z + (0.005 + 0.004 * z * z) * rng.standard_normal(z.shape, np.float32)
    step = rng.choice([0.001, 0.004, 0.01])  # range quantisation of the driver, m
    noisy = np.round(noisy / step) * step
    return np.where(ok & (noisy > 0), noisy, 0.0).astype(np.float32)


def stereo(depth: np.ndarray, k: np.ndarray, rng: np.random.Generator, rgb: np.ndarray | None = None) -> np.ndarray:
    fb = k[0, 0] * rng.uniform(0.05, 0.12)
    sigma_px, step_px = rng.uniform(0.1, 0.5), rng.choice([0.0625, 0.125, 0.25])
    z = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    disparity = fb / np.maximum(z, 1e-6) + sigma_px * rng.standard_normal(z.shape, np.float32)
    disparity = np.round(disparity / step_px) * step_px
    ok = (z > 0) & (disparity >= 1.0) & ~_dilate(_edges(depth), int(rng.integers(1, 4))) & (rng.random(z.shape, np.float32) > 0.03)
    grey = _grey_at(rgb, z.shape)
    if grey is not None:
        ok &= _gradient(grey) >= rng.uniform(2.0, 8.0)  # block matching needs texture
    return np.where(ok, fb / np.maximum(disparity, 1e-6), 0.0).astype(np.float32)


def vio(depth: np.ndarray, rng: np.random.Generator, rgb: np.ndarray | None = None) -> np.ndarray:
    z = depth.ravel()
    valid = np.flatnonzero(np.isfinite(z) & (z > 0))
    n = min(int(rng.integers(150, 1001)), valid.size)
    out = np.zeros(depth.size, np.float32)
    if n == 0:
        return out.reshape(depth.shape)
    grey = _grey_at(rgb, depth.shape)
    if grey is not None:
        weight = _gradient(grey).ravel()[valid].astype(np.float64) ** 2 + 1e-3
        chosen = rng.choice(valid, size=n, replace=False, p=weight / weight.sum())
    else:
        chosen = rng.choice(valid, size=n, replace=False)
    d = z[chosen].astype(np.float64)
    noisy = d * (1.0 + rng.uniform(0.01, 0.1) * rng.standard_normal(n))
    out[chosen] = np.where(noisy > 0, noisy, 0.0)
    return out.reshape(depth.shape)


def outliers(sparse: np.ndarray, rng: np.random.Generator, fraction: float) -> np.ndarray:
    """Replaces `fraction` of the samples with depths uniform in 0.3 m … 1.5 × the largest."""
    out = sparse.copy().ravel()
    idx = np.flatnonzero(out > 0)
    n = int(round(fraction * idx.size))
    if n:
        hit = rng.choice(idx, size=n, replace=False)
        out[hit] = rng.uniform(0.3, 1.5 * float(out[idx].max()) + 0.3, n)
    return out.reshape(sparse.shape)


def wide_holes(sparse: np.ndarray, rng: np.random.Generator, count: int = 0) -> np.ndarray:
    """Removes the samples inside `count` (1–3 when 0) random ellipses whose semi-axes are
    4–20 % of the image's larger side."""
    h, w = sparse.shape
    yy, xx = np.ogrid[:h, :w]
    keep = np.ones(sparse.shape, bool)
    for _ in range(count or int(rng.integers(1, 4))):
        cy, cx = rng.uniform(0, h), rng.uniform(0, w)
        ry, rx = rng.uniform(0.04, 0.2, 2) * max(h, w)
        keep &= ((yy - cy) / ry) ** 2 + ((xx - cx) / rx) ** 2 > 1.0
    return np.where(keep, sparse, 0.0).astype(np.float32)


WIDE_HOLES_P = 0.25
WIDE_HOLE_SENSORS = ("paper", "clean", "random", "tof", "stereo")

MIX = (("paper", 0.25), ("clean", 0.08), ("random", 0.17), ("lidar", 0.12), ("tof", 0.12), ("stereo", 0.12), ("vio", 0.14))


def mix(depth: np.ndarray, k: np.ndarray, rng: np.random.Generator, rgb: np.ndarray | None = None) -> np.ndarray:
    """One sensor per call, drawn from `MIX`; gross outliers in a third of the calls."""
    kind = MIX[rng.choice(len(MIX), p=[p for _, p in MIX])][0]
    if kind == "random":
        out = paper(depth, rng, keep=rng.uniform(0.01, 0.15), noise=rng.uniform(0.0, 0.5))
    elif kind == "lidar":
        out = lidar(depth, k, int(rng.choice([16, 32, 64])), rng)
    else:
        out = apply(kind, depth, k, rng, rgb)
    if kind in WIDE_HOLE_SENSORS and rng.random() < WIDE_HOLES_P:
        out = wide_holes(out, rng)
    if rng.random() < 1.0 / 3.0:
        out = outliers(out, rng, rng.uniform(0.0, 0.03))
    return out


NAMES = ("paper", "clean", "lidar16", "lidar32", "lidar64", "tof", "stereo", "vio", "mix")


def apply(name: str, depth: np.ndarray, k: np.ndarray, rng: np.random.Generator, rgb: np.ndarray | None = None) -> np.ndarray:
    """A named on-the-fly sensor (`NAMES`); `rgb` [3,h,w] (an integer fraction of the depth
    resolution) gives stereo its texture and VIO its corners."""
    if name == "paper":
        return paper(depth, rng)
    if name == "clean":
        return paper(depth, rng, noise=0.0)
    if name.startswith("lidar") and name[5:].isdigit():
        return lidar(depth, k, int(name[5:]), rng)
    if name == "tof":
        return tof(depth, rng)
    if name == "stereo":
        return stereo(depth, k, rng, rgb)
    if name == "vio":
        return vio(depth, rng, rgb)
    if name == "mix":
        return mix(depth, k, rng, rgb)
    raise ValueError(f"unknown sensor '{name}' ({', '.join(NAMES)})")
