"""Batched rotation helpers on MuJoCo quaternions (w, x, y, z), shaped (..., 4)."""

from __future__ import annotations

import torch


def world_axis(index: int, like: torch.Tensor) -> torch.Tensor:
    """(n, 3) copies of one world unit axis for a batch `like` (n, ...), made on its device
    without a host copy, so that a captured CUDA graph may build it."""
    axis = torch.zeros(like.shape[0], 3, device=like.device, dtype=like.dtype)
    axis[:, index] = 1.0
    return axis


def rotate_inverse(quat: torch.Tensor, vector: torch.Tensor) -> torch.Tensor:
    """Express a world-frame vector in the frame `quat` rotates into the world."""
    w = quat[..., :1]
    u = -quat[..., 1:]
    uv = torch.linalg.cross(u, vector, dim=-1)
    return vector + 2.0 * (w * uv + torch.linalg.cross(u, uv, dim=-1))


def yaw(quat: torch.Tensor) -> torch.Tensor:
    w, x, y, z = quat.unbind(-1)
    return torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def z_axis_up(quat: torch.Tensor) -> torch.Tensor:
    """World z component of the body's z axis: 1 upright, 0 on its side, -1 upside down."""
    return 1.0 - 2.0 * (quat[..., 1] ** 2 + quat[..., 2] ** 2)
