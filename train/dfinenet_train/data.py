"""TUM-layout sequences and training pairs.

The layout is TUM RGB-D's (rgb.txt, depth.txt, groundtruth.txt, optional associations.txt)
plus what ``dfinenet sim`` adds (calibration.txt, sparse_<sensor>/ folders). The reading
rules are the Rust reader's (sim/src/tum/reader.rs), so a real TUM sequence loads here and
in the runtime the same way: greedy nearest-timestamp association within 20 ms, ground truth
interpolated between samples at most 0.1 s apart, intrinsics from calibration.txt, else given,
else from a freiburg1/2/3 folder name; depth PNG factor 5000 unless calibration says otherwise.
Errors name the file and line.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image
from scipy.spatial.transform import Rotation, Slerp

from . import sensors
from .augment import augment_pair

PRESETS = {  # width, height, fx, fy, cx, cy (design §5)
    "fr1": (640, 480, 517.3, 516.5, 318.6, 255.3),
    "fr2": (640, 480, 520.9, 521.0, 325.1, 249.7),
    "fr3": (640, 480, 535.4, 539.2, 320.1, 247.6),
}


class TumError(Exception):
    pass


def _read_list(path: Path) -> list[tuple[int, list[str]]]:
    try:
        text = path.read_text()
    except OSError as e:
        raise TumError(f"{path}: {e.strerror}") from e
    return [(n, line.split()) for n, line in enumerate(text.splitlines(), 1) if line.strip() and not line.lstrip().startswith("#")]


def _number(path: Path, line: int, s: str) -> float:
    try:
        x = float(s)
    except ValueError:
        raise TumError(f"{path}:{line}: '{s}' is not a number") from None
    if not np.isfinite(x):
        raise TumError(f"{path}:{line}: '{s}' is not a number")
    return x


def _expect(path: Path, line: int, fields: list[str], n: int, what: str) -> None:
    if len(fields) != n:
        raise TumError(f"{path}:{line}: expected {n} fields ({what}), got {len(fields)}")


def associate(a: list[float], b: list[float], max_dt: float = 0.02) -> list[tuple[int, int]]:
    """Greedy nearest-timestamp matching, as TUM's associate.py."""
    cand = sorted((abs(ta - tb), i, j) for i, ta in enumerate(a) for j, tb in enumerate(b) if abs(ta - tb) <= max_dt)
    used_a, used_b, pairs = set(), set(), []
    for _, i, j in cand:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    return sorted(pairs)


@dataclass
class TumSequence:
    root: Path
    k: np.ndarray  # 3×3 intrinsics at the sensor resolution
    size: tuple[int, int]  # width, height
    depth_factor: float
    timestamps: list[float]
    rgb: list[Path]
    depth: list[Path]
    world_from_cam: list[np.ndarray | None]  # 4×4 or None without ground truth
    sensors: list[str] = field(default_factory=list)

    @classmethod
    def open(cls, root: str | Path, intrinsics: tuple[float, ...] | None = None) -> "TumSequence":
        root = Path(root)
        if not root.is_dir():
            raise TumError(f"{root}: not a folder")
        calib = root / "calibration.txt"
        if calib.exists():
            vals = {}
            for line, f in _read_list(calib):
                _expect(calib, line, f, 2, "key value")
                vals[f[0]] = _number(calib, line, f[1])
            try:
                w, h, fx, fy, cx, cy = (vals[k] for k in ("width", "height", "fx", "fy", "cx", "cy"))
            except KeyError as e:
                raise TumError(f"{calib}: missing key {e}") from None
            factor = vals.get("depth_factor", 5000.0)
        elif intrinsics is not None:
            w, h, fx, fy, cx, cy = intrinsics
            factor = 5000.0
        else:
            preset = next((p for p, n in zip(PRESETS, ("freiburg1", "freiburg2", "freiburg3")) if n in str(root)), None)
            if preset is None:
                raise TumError(f"{root}: no calibration.txt and no intrinsics given")
            w, h, fx, fy, cx, cy = PRESETS[preset]
            factor = 5000.0
        k = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.float64)

        assoc = root / "associations.txt"
        rows: list[tuple[float, Path, Path, str]] = []
        if assoc.exists():
            for line, f in _read_list(assoc):
                _expect(assoc, line, f, 4, "t rgb t depth")
                rows.append((_number(assoc, line, f[0]), root / f[1], root / f[3], f"{assoc}:{line}"))
        else:
            lists = []
            for name in ("rgb.txt", "depth.txt"):
                p = root / name
                entries = []
                for line, f in _read_list(p):
                    _expect(p, line, f, 2, "timestamp filename")
                    entries.append((_number(p, line, f[0]), root / f[1], f"{p}:{line}"))
                lists.append(entries)
            for i, j in associate([e[0] for e in lists[0]], [e[0] for e in lists[1]]):
                rows.append((lists[0][i][0], lists[0][i][1], lists[1][j][1], lists[0][i][2]))
        for t, r, d, at in rows:
            for f in (r, d):
                if not f.exists():
                    raise TumError(f"{at}: {f} does not exist")
        if not rows:
            raise TumError(f"{root}: no associated rgb/depth frames")
        rows.sort(key=lambda r: r[0])
        times = [r[0] for r in rows]
        gt_path = root / "groundtruth.txt"
        poses: list[np.ndarray | None] = [None] * len(rows)
        if gt_path.exists():
            poses = _groundtruth_at(gt_path, times)
        found = sorted(p.name[len("sparse_") :] for p in root.iterdir() if p.is_dir() and p.name.startswith("sparse_"))
        return cls(root, k, (int(w), int(h)), factor, times, [r[1] for r in rows], [r[2] for r in rows], poses, found)

    def __len__(self) -> int:
        return len(self.timestamps)

    def read_rgb(self, i: int) -> np.ndarray:
        img = _read_png(self.rgb[i])
        if img.ndim != 3 or img.shape[2] < 3 or img.dtype != np.uint8:
            raise TumError(f"{self.rgb[i]}: expected an 8-bit RGB image, got shape {img.shape} {img.dtype}")
        self._check_size(self.rgb[i], img)
        return img[..., :3]

    def _depth_png(self, path: Path) -> np.ndarray:
        img = _read_png(path)
        if img.ndim != 2 or img.dtype not in (np.uint16, np.int32):
            raise TumError(f"{path}: expected a 16-bit grey depth PNG, got shape {img.shape} {img.dtype}")
        self._check_size(path, img)
        return img.astype(np.float32) / self.depth_factor

    def read_depth(self, i: int) -> np.ndarray:
        return self._depth_png(self.depth[i])

    def read_sensor(self, name: str, i: int) -> np.ndarray:
        return self._depth_png(self.root / f"sparse_{name}" / self.depth[i].name)

    def _check_size(self, path: Path, img: np.ndarray) -> None:
        if (img.shape[1], img.shape[0]) != self.size:
            raise TumError(f"{path}: {img.shape[1]}×{img.shape[0]} but the calibration says {self.size[0]}×{self.size[1]}")


def _read_png(path: Path) -> np.ndarray:
    try:
        with Image.open(path) as im:
            return np.array(im)
    except (OSError, ValueError) as e:
        raise TumError(f"{path}: unreadable image ({e})") from e


def _groundtruth_at(path: Path, times: list[float]) -> list[np.ndarray | None]:
    samples = []
    for line, f in _read_list(path):
        _expect(path, line, f, 8, "timestamp tx ty tz qx qy qz qw")
        v = [_number(path, line, s) for s in f]
        if abs(np.linalg.norm(v[4:]) - 1.0) > 1e-3:
            raise TumError(f"{path}:{line}: quaternion norm {np.linalg.norm(v[4:])} is not 1")
        samples.append(v)
    samples.sort(key=lambda v: v[0])
    if not samples:
        return [None] * len(times)
    ts = np.array([s[0] for s in samples])
    rot = Rotation.from_quat([s[4:] for s in samples])
    out: list[np.ndarray | None] = []
    for t in times:
        k = int(np.searchsorted(ts, t))
        if k < len(ts) and abs(ts[k] - t) < 1e-6:
            i0 = i1 = k
        elif 0 < k < len(ts) and ts[k] - ts[k - 1] <= 0.1:
            i0, i1 = k - 1, k
        else:
            out.append(None)
            continue
        m = np.eye(4)
        if i0 == i1:
            m[:3, :3] = rot[i0].as_matrix()
            m[:3, 3] = samples[i0][1:4]
        else:
            s = (t - ts[i0]) / (ts[i1] - ts[i0])
            m[:3, :3] = Slerp([0.0, 1.0], rot[[i0, i1]])([s]).as_matrix()[0]
            m[:3, 3] = (1 - s) * np.array(samples[i0][1:4]) + s * np.array(samples[i1][1:4])
        out.append(m)
    return out


# ---- resizing to the model resolution (the runtime's rules) -------------------------------


def resize_rgb(rgb: np.ndarray, h: int, w: int) -> np.ndarray:
    """Area resampling (the runtime's for RGB), u8 HxWx3 → float 0..1 3xhxw."""
    x = torch.from_numpy(rgb).permute(2, 0, 1).float()[None] / 255.0
    if x.shape[-2:] != (h, w):
        x = F.interpolate(x, size=(h, w), mode="area")
    return x[0].numpy()


def resize_rgb8(rgb: np.ndarray, h: int, w: int) -> np.ndarray:
    """The same, rounded back to u8 3xhxw: how images are kept in memory and in references."""
    return (resize_rgb(rgb, h, w) * 255.0 + 0.5).astype(np.uint8)


def resize_depth(depth: np.ndarray, h: int, w: int) -> np.ndarray:
    """Block mean of the valid samples (contract version 2, the runtime's rule for integer
    ratios): unbiased for noisy samples, missing stays missing, never blended with zeros.
    Used for sparse input and for supervision alike."""
    sh, sw = depth.shape
    if (sh, sw) == (h, w):
        return np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    if sh % h or sw % w:
        raise TumError(f"depth {sw}×{sh} is not an integer multiple of the model's {w}×{h}")
    fy, fx = sh // h, sw // w
    blocks = depth.reshape(h, fy, w, fx)
    valid = np.isfinite(blocks) & (blocks > 0)
    count = valid.sum((1, 3))
    total = np.where(valid, blocks, 0.0).sum((1, 3), dtype=np.float64)
    return np.where(count > 0, total / np.maximum(count, 1), 0.0).astype(np.float32)


# ---- training pairs -------------------------------------------------------------------------


@dataclass
class LoadedSequence:
    """One sequence in memory: images and supervision at the model resolution, ground truth
    also at the sensor resolution, where the sensor models corrupt it (as a real sensor
    would) before the runtime's own downsampling — so training sees what deployment sees
    (density and noise after the block reduction)."""

    name: str
    rgb: torch.Tensor  # [N,3,H,W] uint8, area-resized
    gt: torch.Tensor  # [N,1,H,W] float32 metres, 0 = missing (nearest valid surface)
    gt_sensor: torch.Tensor  # [N,h_s,w_s] float16 metres at the sensor resolution
    k: np.ndarray  # 3×3 at H×W
    k_sensor: np.ndarray  # 3×3 at the sensor resolution
    folder_sensors: dict[str, torch.Tensor]  # name → [N,1,H,W], already at H×W


def load_sequence(seq: TumSequence, h: int, w: int, folder_sensors: tuple[str, ...] = ("stereo", "tof")) -> LoadedSequence:
    rgb = np.stack([resize_rgb8(seq.read_rgb(i), h, w) for i in range(len(seq))])
    gt_sensor = np.stack([seq.read_depth(i) for i in range(len(seq))])
    gt = np.stack([resize_depth(d, h, w) for d in gt_sensor])[:, None]
    from .geometry import scale_intrinsics

    k = scale_intrinsics(torch.from_numpy(seq.k), w / seq.size[0], h / seq.size[1]).numpy()
    sens = {}
    for name in folder_sensors:
        if name in seq.sensors:
            sens[name] = torch.from_numpy(np.stack([resize_depth(seq.read_sensor(name, i), h, w) for i in range(len(seq))])[:, None])
    return LoadedSequence(seq.root.name, torch.from_numpy(rgb), torch.from_numpy(gt), torch.from_numpy(gt_sensor.astype(np.float16)), k, seq.k.copy(), sens)


class PairSampler:
    """Random consecutive pairs from in-memory sequences, sparse input corrupted on the fly
    at the sensor resolution and reduced to the model's as the runtime does."""

    def __init__(
        self, sequences: list[LoadedSequence], sensor: str = "mix", seed: int = 0, folder_sensor_p: float = 0.15, augment: bool = True, weights: list[float] | None = None
    ):
        keep = [i for i, s in enumerate(sequences) if s.rgb.shape[0] >= 2]
        if not keep:
            raise ValueError("no sequence with at least two frames")
        self.seqs = [sequences[i] for i in keep]
        w = np.array([weights[i] if weights else 1.0 for i in keep], np.float64)
        self.p = w / w.sum()  # chance of drawing each sequence
        self.sensor, self.folder_sensor_p, self.augment = sensor, folder_sensor_p, augment
        self.rng = np.random.default_rng(seed)

    def _sparse(self, s: LoadedSequence, i: int) -> np.ndarray:
        if self.sensor == "mix" and s.folder_sensors and self.rng.random() < self.folder_sensor_p:
            name = list(s.folder_sensors)[self.rng.integers(len(s.folder_sensors))]
            return s.folder_sensors[name][i, 0].numpy()
        h, w = s.gt.shape[-2:]
        measured = sensors.apply(self.sensor, s.gt_sensor[i].float().numpy(), s.k_sensor, self.rng, s.rgb[i].numpy())
        return resize_depth(measured, h, w)

    def batch(self, n: int) -> dict[str, torch.Tensor]:
        out: dict[str, list] = {k: [] for k in ("rgb_prev", "rgb_cur", "sparse_prev", "sparse_cur", "gt_prev", "gt_cur", "k")}
        for _ in range(n):
            s = self.seqs[self.rng.choice(len(self.seqs), p=self.p)]
            i = int(self.rng.integers(1, s.rgb.shape[0]))
            rgb = [s.rgb[i - 1].float() / 255.0, s.rgb[i].float() / 255.0]
            if self.augment:
                rgb = augment_pair(rgb, self.rng)
            for tag, j, image in (("prev", i - 1, rgb[0]), ("cur", i, rgb[1])):
                out[f"rgb_{tag}"].append(image)
                out[f"gt_{tag}"].append(s.gt[j])
                out[f"sparse_{tag}"].append(torch.from_numpy(self._sparse(s, j))[None])
            out["k"].append(torch.from_numpy(s.k).float())
        return {k: torch.stack(v) for k, v in out.items()}


def normalise_rgb(x: torch.Tensor) -> torch.Tensor:
    """0..1 → the contract's (x − 0.5)/0.5."""
    return (x - 0.5) / 0.5


def pose_input(rgb_cur: torch.Tensor, rgb_prev: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """The pose graph's `frames`: current then previous image, area-resized, normalised."""
    x = torch.cat([rgb_cur, rgb_prev], 1)
    if x.shape[-2:] != (h, w):
        x = F.interpolate(x, size=(h, w), mode="area")
    return normalise_rgb(x)
