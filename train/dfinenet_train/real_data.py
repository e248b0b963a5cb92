"""Real RGB-D sequences from public repositories → TUM-layout folders outside the repository.

  python -m dfinenet_train.real_data [--mirror /work/.mirror] [--out /var/tmp/dfinenet-real] [NAME ...]

Reads ``train/real_data_sources.json`` (repository, commit, path, licence and split of every
source; the data itself is never copied into this repository) and writes, for each usable
source (split ``train`` or ``validation``), ``OUT/NAME/`` in the layout ``dfinenet`` and
``dfinenet_train.data`` read: rgb/, depth/, rgb.txt, depth.txt, groundtruth.txt when poses
exist, calibration.txt when the intrinsics are not TUM's. Sources are read from bare git
mirrors (``MIRROR/owner+name/repo``, as the fetch tool leaves them) with ``git archive`` and
``git show`` at the recorded commit, so the bytes are the recorded ones. Sources marked
``reserved-do-not-use`` are refused by name.

Layouts: ``tum`` (a TUM RGB-D folder, optionally with its ground truth from another
repository), ``7scenes`` (Microsoft 7-Scenes frames: frame-N.color.jpg, frame-N.depth.png
in mm, frame-N.pose.txt camera-to-world 4×4, camera-intrinsics.txt; ``frame_range`` picks a
part, so that one recording can give a training and a validation part with a gap between) and
``kitti_frames`` (single KITTI depth-completion frames with their LiDAR scan, no poses).
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
import shutil
import tarfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

SOURCES = Path(__file__).resolve().parents[1] / "real_data_sources.json"
USABLE = ("train", "validation")
RATE_HZ = 30.0


def _git_dir(mirror: Path, repo: str) -> Path:
    d = mirror / repo.replace("/", "+") / "repo"
    if not d.exists():
        raise SystemExit(f"{repo}: no mirror at {d} (fetch github:{repo} first)")
    return d


def _show(git: Path, commit: str, path: str) -> bytes:
    return subprocess.run(["git", f"--git-dir={git}", "show", f"{commit}:{path}"], check=True, capture_output=True).stdout


def _archive(git: Path, commit: str, path: str, out: Path) -> None:
    """Extracts `path` of `commit` into `out`, without the leading `path/`."""
    tar = subprocess.run(["git", f"--git-dir={git}", "archive", "--format=tar", commit, path], check=True, capture_output=True).stdout
    prefix = path.rstrip("/") + "/"
    with tarfile.open(fileobj=io.BytesIO(tar)) as t:
        for m in t.getmembers():
            if not m.isfile() or not m.name.startswith(prefix):
                continue
            dest = out / m.name[len(prefix) :]
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_bytes(t.extractfile(m).read())


def _tum(src: dict, mirror: Path, out: Path) -> None:
    _archive(_git_dir(mirror, src["repo"]), src["commit"], src["path_in_repo"], out)
    gt = src.get("groundtruth") or ""
    if gt.startswith("github:"):
        repo, rest = gt[len("github:") :].split("@", 1)
        commit, path = rest.split(":", 1)
        (out / "groundtruth.txt").write_bytes(_show(_git_dir(mirror, repo), commit, path))
    if "intrinsics" in src:  # the folder is not named after its TUM sequence any more
        _write_calibration(out, src["intrinsics"], src["depth_factor"])


def _write_calibration(out: Path, k: dict, depth_factor: float) -> None:
    keys = ("width", "height", "fx", "fy", "cx", "cy")
    (out / "calibration.txt").write_text("".join(f"{key} {k[key]}\n" for key in keys) + f"depth_factor {depth_factor}\n")


def _seven_scenes(src: dict, mirror: Path, out: Path) -> None:
    _archive(_git_dir(mirror, src["repo"]), src["commit"], src["path_in_repo"], out / "raw")
    raw = out / "raw"
    k = np.loadtxt(raw / "camera-intrinsics.txt")
    frames = sorted(p.name[: -len(".color.jpg")] for p in raw.glob("frame-*.color.jpg"))
    start, stop = src.get("frame_range", (0, len(frames)))
    frames = frames[start:stop]
    (out / "rgb").mkdir(exist_ok=True)
    (out / "depth").mkdir(exist_ok=True)
    rgb_lines, depth_lines, gt_lines = ["# color images"], ["# depth maps"], ["# timestamp tx ty tz qx qy qz qw"]
    for i, f in enumerate(frames):
        t = f"{i / RATE_HZ:.6f}"
        (raw / f"{f}.color.jpg").replace(out / "rgb" / f"{f}.jpg")
        (raw / f"{f}.depth.png").replace(out / "depth" / f"{f}.png")
        rgb_lines.append(f"{t} rgb/{f}.jpg")
        depth_lines.append(f"{t} depth/{f}.png")
        m = np.loadtxt(raw / f"{f}.pose.txt")
        q = Rotation.from_matrix(m[:3, :3]).as_quat()
        gt_lines.append(" ".join([t, *(f"{v:.9f}" for v in m[:3, 3]), *(f"{v:.9f}" for v in q)]))
    (out / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (out / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    (out / "groundtruth.txt").write_text("\n".join(gt_lines) + "\n")
    _write_calibration(out, {"width": 640, "height": 480, "fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2], "cy": k[1, 2]}, src["depth_factor"])
    shutil.rmtree(raw)


def _kitti_frames(src: dict, mirror: Path, out: Path) -> None:
    """Single KITTI depth-completion frames (N/rgb.png, N/sparse_depth.png = velodyne_raw,
    N/gt_depth.png = annotated ground truth, 16-bit, metres × 256) as one folder: rgb/, depth/
    (the ground truth) and sparse_velodyne/ (the scan, `dfinenet run --sensor velodyne`), a
    second apart, so that the engine takes each as a new start (a time gap)."""
    git = _git_dir(mirror, src["repo"])
    for d in ("rgb", "depth", "sparse_velodyne"):
        (out / d).mkdir(exist_ok=True)
    rgb_lines, depth_lines = ["# color images"], ["# depth maps"]
    for i, frame in enumerate(src["frame_ids"]):
        t = f"{float(i):.6f}"
        for d, name in (("rgb", "rgb.png"), ("depth", "gt_depth.png"), ("sparse_velodyne", "sparse_depth.png")):
            (out / d / f"{t}.png").write_bytes(_show(git, src["commit"], f"{src['path_in_repo']}/{frame}/{name}"))
        rgb_lines.append(f"{t} rgb/{t}.png")
        depth_lines.append(f"{t} depth/{t}.png")
    (out / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (out / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    _write_calibration(out, src["intrinsics"], src["depth_factor"])


LAYOUTS = {"tum": _tum, "7scenes": _seven_scenes, "kitti_frames": _kitti_frames}


def sources(split: str | None = None) -> list[dict]:
    entries = json.loads(SOURCES.read_text())
    return [s for s in entries if split is None or s["split"] == split]


def materialise(src: dict, mirror: Path, out_root: Path) -> Path:
    if src["split"] not in USABLE:
        raise SystemExit(f"{src['name']}: split '{src['split']}' — reserved or unusable, never extracted")
    out = out_root / src["name"]
    if (out / "rgb.txt").exists():
        return out
    # written beside and renamed when whole: a run stopped half way (a mirror missing for the
    # ground truth, say) must not leave a folder that the next run takes as done
    partial = out_root / (src["name"] + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    LAYOUTS[src.get("layout", "tum")](src, mirror, partial)
    shutil.rmtree(out, ignore_errors=True)
    partial.rename(out)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m dfinenet_train.real_data", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mirror", default="/work/.mirror", help="folder of bare git mirrors (owner+name/repo)")
    ap.add_argument("--out", default="/var/tmp/dfinenet-real")
    ap.add_argument("names", nargs="*", help="sources to extract (default: every usable source with a layout)")
    a = ap.parse_args(argv)
    chosen = [s for s in sources() if (s["name"] in a.names) or (not a.names and s["split"] in USABLE and "layout" in s)]
    missing = set(a.names) - {s["name"] for s in chosen}
    if missing:
        raise SystemExit(f"unknown sources: {', '.join(sorted(missing))}")
    for s in chosen:
        print(f"{s['name']}: {materialise(s, Path(a.mirror), Path(a.out))}")


if __name__ == "__main__":
    main()
