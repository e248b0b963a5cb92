"""Pose convention and view synthesis, the same as the runtime's (design §4).

vec6 = [tx, ty, tz, rx, ry, rz] (metres, radians); R = Rx(rx)·Ry(ry)·Rz(rz) (SfMLearner);
[R|t] is T_prev←cur: it maps points from the current camera frame into the previous one.
Pixel coordinates put the centre of pixel (0, 0) at (0, 0), as the intrinsics do.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def euler_xyz_to_matrix(r: torch.Tensor) -> torch.Tensor:
    """[..., 3] angles → [..., 3, 3] rotation Rx·Ry·Rz."""
    rx, ry, rz = r.unbind(-1)
    one, zero = torch.ones_like(rx), torch.zeros_like(rx)
    cx, sx, cy, sy, cz, sz = rx.cos(), rx.sin(), ry.cos(), ry.sin(), rz.cos(), rz.sin()
    mx = torch.stack([one, zero, zero, zero, cx, -sx, zero, sx, cx], -1).unflatten(-1, (3, 3))
    my = torch.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], -1).unflatten(-1, (3, 3))
    mz = torch.stack([cz, -sz, zero, sz, cz, zero, zero, zero, one], -1).unflatten(-1, (3, 3))
    return mx @ my @ mz


def pose_vec_to_matrix(vec: torch.Tensor) -> torch.Tensor:
    """[B, 6] → [B, 4, 4] homogeneous T_prev←cur."""
    b = vec.shape[0]
    t = torch.zeros(b, 4, 4, dtype=vec.dtype, device=vec.device)
    t[:, :3, :3] = euler_xyz_to_matrix(vec[:, 3:])
    t[:, :3, 3] = vec[:, :3]
    t[:, 3, 3] = 1.0
    return t


def invert_rigid(t: torch.Tensor) -> torch.Tensor:
    """Inverse of [B, 4, 4] rigid transforms."""
    r, p = t[:, :3, :3], t[:, :3, 3:]
    out = torch.zeros_like(t)
    out[:, :3, :3] = r.transpose(1, 2)
    out[:, :3, 3:] = -r.transpose(1, 2) @ p
    out[:, 3, 3] = 1.0
    return out


def scale_intrinsics(k: torch.Tensor, sx: float, sy: float) -> torch.Tensor:
    """Intrinsics of an image resized by (sx, sy), pixel centres at integer coordinates."""
    out = k.clone()
    out[..., 0, 0] = k[..., 0, 0] * sx
    out[..., 1, 1] = k[..., 1, 1] * sy
    out[..., 0, 2] = (k[..., 0, 2] + 0.5) * sx - 0.5
    out[..., 1, 2] = (k[..., 1, 2] + 0.5) * sy - 0.5
    return out


def pixel_grid(h: int, w: int, dtype=torch.float32, device=None) -> torch.Tensor:
    """[3, H·W] homogeneous pixel coordinates (u, v, 1)."""
    v, u = torch.meshgrid(torch.arange(h, dtype=dtype, device=device), torch.arange(w, dtype=dtype, device=device), indexing="ij")
    return torch.stack([u.flatten(), v.flatten(), torch.ones_like(u).flatten()])


def inverse_warp(source: torch.Tensor, target_depth: torch.Tensor, source_from_target: torch.Tensor, k: torch.Tensor):
    """Synthesises the target view from `source`.

    Each target pixel is lifted with `target_depth` [B,1,H,W] (metres), moved into the source
    camera with `source_from_target` [B,4,4], projected with `k` [B,3,3] and `source` [B,C,H,W]
    is sampled there bilinearly. Returns (warped [B,C,H,W], valid [B,1,H,W]) where valid marks
    points in front of the source camera that land inside its image.
    """
    b, _, h, w = source.shape
    pix = pixel_grid(h, w, source.dtype, source.device)
    rays = torch.linalg.inv(k) @ pix  # [B,3,HW]
    points = rays * target_depth.reshape(b, 1, h * w)
    moved = source_from_target[:, :3, :3] @ points + source_from_target[:, :3, 3:]
    proj = k @ moved
    z = proj[:, 2:3]
    in_front = z > 1e-3
    z = torch.where(in_front, z, torch.ones_like(z))
    u, v = proj[:, 0:1] / z, proj[:, 1:2] / z
    gx, gy = 2.0 * u / (w - 1) - 1.0, 2.0 * v / (h - 1) - 1.0
    grid = torch.cat([gx, gy], 1).reshape(b, 2, h, w).permute(0, 2, 3, 1)
    warped = F.grid_sample(source, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    inside = (gx.abs() <= 1.0) & (gy.abs() <= 1.0) & in_front
    return warped, inside.reshape(b, 1, h, w).to(source.dtype)
