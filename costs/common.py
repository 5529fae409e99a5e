"""Residuals several cost models share: where to push from, heading error, uprightness."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from tasks.geometry import yaw, z_axis_up

if TYPE_CHECKING:
    from tasks.env import Env


def push_direction(source: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Unit planar direction (n, 2) from an object at `source` towards `target`."""
    offset = target[:, :2] - source[:, :2]
    return offset / offset.norm(dim=1, keepdim=True).clamp_min(1e-6)


def behind(point: torch.Tensor, direction: torch.Tensor, distance: float, height: torch.Tensor | float) -> torch.Tensor:
    """(n, 3): `distance` behind `point` against `direction`, at `height`."""
    xy = point[:, :2] - distance * direction
    if isinstance(height, torch.Tensor):
        z = height.to(point).expand(point.shape[0])
    else:  # a number: filled on the device, no host copy (the planner's step is graph-captured)
        z = torch.full((point.shape[0],), height, device=point.device, dtype=point.dtype)
    return torch.cat([xy, z[:, None]], dim=1)


def heading_error(env: Env, target: torch.Tensor) -> torch.Tensor:
    """1 - cos(angle between the base heading and the direction to `target`), (n,)."""
    offset = target[:, :2] - env.sensor("base_pos")[:, :2]
    bearing = torch.atan2(offset[:, 1], offset[:, 0])
    return 1.0 - torch.cos(bearing - yaw(env.sensor("base_quat")))


def tilt(env: Env) -> torch.Tensor:
    """0 upright, 2 upside down."""
    return 1.0 - z_axis_up(env.sensor("base_quat"))


def base_speed(env: Env) -> torch.Tensor:
    base = env.task.robot.limits.base_size
    return (env.controller.command[:, :base].float() ** 2).sum(dim=1)


def arm_posture(env: Env) -> torch.Tensor:
    base = env.task.robot.limits.base_size
    offset = env.controller.command[:, base:] - env.controller.home_command[base:]
    return (offset.float() ** 2).sum(dim=1)


def limb_contact(env: Env) -> torch.Tensor:
    """How many part groups other than the arm (legs, body) touch the object, (n,): the
    paper's leg and body contact terms, which turn kicks and shoves into arm pushes."""
    touching = env.task.touching(env).float()
    groups = list(env.task.robot.part_groups)
    if "arm" not in groups:
        return touching.sum(dim=1)
    # all groups less the arm's column: a list index would copy it to the device, which a
    # captured CUDA graph (the planner's rollout step) cannot do
    return touching.sum(dim=1) - touching[:, groups.index("arm")]
