"""RGB augmentation for training pairs, so simulated images do not look simulated to the net
and a real camera's do not surprise it: exposure and gamma, white balance, blur, sensor noise
and JPEG compression. One draw of exposure, gamma, white balance, blur and JPEG quality per
pair (both frames get them, so the photometric loss still compares like with like); noise is
drawn per frame, as a sensor's is.
"""

from __future__ import annotations

import io

import numpy as np
import torch
from PIL import Image
from scipy.ndimage import gaussian_filter


def _jpeg(x: np.ndarray, quality: int) -> np.ndarray:
    """[3,h,w] in 0..1 through a JPEG encoder and back."""
    img = Image.fromarray((x.transpose(1, 2, 0) * 255.0 + 0.5).clip(0, 255).astype(np.uint8))
    buf = io.BytesIO()
    img.save(buf, format="JPEG", quality=int(quality))
    buf.seek(0)
    with Image.open(buf) as back:
        return np.asarray(back.convert("RGB"), np.float32).transpose(2, 0, 1) / 255.0


def augment_pair(frames: list[torch.Tensor], rng: np.random.Generator, p: float = 0.8) -> list[torch.Tensor]:
    """`frames`: [3,h,w] float 0..1 each; returns new tensors (the inputs are not changed)."""
    if rng.random() >= p:
        return frames
    gain = float(np.exp(rng.uniform(-0.5, 0.4)))
    gamma = float(np.exp(rng.uniform(-0.25, 0.25)))
    balance = np.exp(rng.uniform(-0.12, 0.12, 3)).astype(np.float32)[:, None, None]
    blur = rng.uniform(0.3, 1.2) if rng.random() < 0.3 else 0.0
    noise = rng.uniform(0.0, 0.03) if rng.random() < 0.5 else 0.0
    quality = int(rng.integers(30, 91)) if rng.random() < 0.3 else 0
    out = []
    for f in frames:
        x = f.numpy().astype(np.float32)
        x = np.clip(x * gain * balance, 0.0, 1.0) ** gamma
        if blur:
            x = gaussian_filter(x, sigma=(0, blur, blur))
        if noise:
            x = x + noise * rng.standard_normal(x.shape).astype(np.float32)
        x = np.clip(x, 0.0, 1.0)
        if quality:
            x = _jpeg(x, quality)
        out.append(torch.from_numpy(np.ascontiguousarray(x, np.float32)))
    return out
