"""Depth sensor models applied on the fly to ground-truth depth (design §6).

The same models as the simulator's (`sim/src/sensors.rs`), so that training can corrupt any
ground truth — a real TUM Kinect map as well as a simulated one — with an explicit seed:
- ``paper``: keep a random fraction (7 %) of valid pixels, add N(0, (f·D)²) with f = 0.5,
  drop samples that become ≤ 0;
- ``lidar``: 16/32/64 scanlines of constant elevation over the image, range noise 2 cm;
- a ``mix`` draws one of those per sample (paper protocol half the time, else a random keep
  fraction / noise level or a LiDAR), for robustness to the sensor actually fitted.
Stereo and ToF need the rendered texture and edges; they come from the sequence's
``sparse_stereo`` / ``sparse_tof`` folders when present.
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


def mix(depth: np.ndarray, k: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One sensor per call: the paper protocol half the time, otherwise a random density and
    noise level (1–15 %, f = 0–0.5) or a 16/32/64-beam LiDAR."""
    u = rng.random()
    if u < 0.5:
        return paper(depth, rng)
    if u < 0.8:
        return paper(depth, rng, keep=rng.uniform(0.01, 0.15), noise=rng.uniform(0.0, 0.5))
    return lidar(depth, k, int(rng.choice([16, 32, 64])), rng)


def apply(name: str, depth: np.ndarray, k: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A named on-the-fly sensor: paper, clean (7 %, no noise), lidar16/32/64, mix."""
    if name == "paper":
        return paper(depth, rng)
    if name == "clean":
        return paper(depth, rng, noise=0.0)
    if name.startswith("lidar") and name[5:].isdigit():
        return lidar(depth, k, int(name[5:]), rng)
    if name == "mix":
        return mix(depth, k, rng)
    raise ValueError(f"unknown sensor '{name}' (paper, clean, lidar16, lidar32, lidar64, mix)")
