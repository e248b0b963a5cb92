#!/usr/bin/env python3
"""Where a run's depth error lies: its squared error split by each pixel's distance to the
nearest input sample, beside nearest-neighbour fill of the same samples.

Needs a `dfinenet run --save-sparse` output folder (depth/, sparse/, run.json, which names the
ground-truth sequence); pixels are those with ground truth, errors pooled over all frames.

  /var/tmp/dfinenet-venv/bin/python scripts/error_by_sample_distance.py RUN_DIR
"""

import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage

# Distance bands in pixels: at a sample, the 9×9 spread's reach, the hole fill's blend in,
# its full weight and fade, beyond its reach (docs/design.md §4, "Samples at sensor resolution").
BANDS = [(0.0, 0.5), (0.5, 2.0), (2.0, 6.0), (6.0, 16.0), (16.0, np.inf)]


def listed(path: Path) -> list[str]:
    return [line.split()[1] for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]


def main(run: Path) -> None:
    meta = json.loads((run / "run.json").read_text())
    seq, factor = Path(meta["input"]), float(meta["depth_factor"])
    truth = {Path(f).name: seq / f for f in listed(seq / "depth.txt")}
    sums = {key: np.zeros(len(BANDS)) for key in ("ours", "nearest", "pixels")}
    predictions = [run / f for f in listed(run / "depth.txt")]
    # `run` writes a frame's samples under its depth map's name and its prediction in order
    names = [name for name in truth if (run / "sparse" / name).exists()][: len(predictions)]
    if not names:
        sys.exit(f"{run}/sparse: no saved samples (run with --save-sparse)")
    read = lambda p: np.asarray(Image.open(p), np.float64) / factor
    for prediction, name in zip(predictions, names):
        gt, samples, ours = read(truth[name]), read(run / "sparse" / name), read(prediction)
        distance, (iy, ix) = ndimage.distance_transform_edt(samples <= 0, return_indices=True)
        nearest = samples[iy, ix]
        for b, (lo, hi) in enumerate(BANDS):
            m = (gt > 0) & (distance >= lo) & (distance < hi)
            sums["ours"][b] += ((ours[m] - gt[m]) ** 2).sum()
            sums["nearest"][b] += ((nearest[m] - gt[m]) ** 2).sum()
            sums["pixels"][b] += m.sum()
    pixels = sums["pixels"].sum()
    print(f"{run.name}: {len(names)} frames, {meta['sparse_input']}")
    print("| distance to nearest sample (px) | pixels | ours: share of squared error | RMSE (mm) | nearest fill: share | RMSE (mm) |")
    print("|---|---:|---:|---:|---:|---:|")
    for b, (lo, hi) in enumerate(BANDS):
        n = max(sums["pixels"][b], 1)
        rmse = lambda key: 1000 * np.sqrt(sums[key][b] / n)
        share = lambda key: sums[key][b] / max(sums[key].sum(), 1e-12)
        print(f"| {lo:g}–{hi:g} | {sums['pixels'][b] / pixels:.1%} | {share('ours'):.1%} | {rmse('ours'):.0f} | {share('nearest'):.1%} | {rmse('nearest'):.0f} |")
    pooled = lambda key: 1000 * np.sqrt(sums[key].sum() / pixels)
    print(f"| all (pooled) | 100 % | | {pooled('ours'):.0f} | | {pooled('nearest'):.0f} |")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(Path(sys.argv[1]))
