"""Writing initial poses of free bodies (robot base, objects) into selected worlds."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from tasks.env import Env


def yaw_quat(yaw: torch.Tensor) -> torch.Tensor:
    zeros = torch.zeros_like(yaw)
    return torch.stack([torch.cos(yaw / 2), zeros, zeros, torch.sin(yaw / 2)], dim=1)


def tilt_quat(yaw: torch.Tensor, roll: float) -> torch.Tensor:
    """Yaw about world z, then a fixed roll about the body x axis (e.g. stand a tire up)."""
    half = roll / 2
    roll_quat = torch.tensor([math.cos(half), math.sin(half), 0.0, 0.0], dtype=yaw.dtype)
    w1, x1, y1, z1 = yaw_quat(yaw).unbind(1)
    w2, x2, y2, z2 = roll_quat
    return torch.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        dim=1,
    )


def place_free_body(env: Env, joint: str, worlds: torch.Tensor, position: torch.Tensor, quat: torch.Tensor) -> None:
    """Set a free joint's position (n, 3) and orientation (n, 4) in `worlds`, at rest."""
    model = env.model
    qpos = int(model.joint(joint).qposadr[0])
    qvel = int(model.joint(joint).dofadr[0])
    sim = env.sim
    sim.qpos[worlds, qpos : qpos + 3] = position.to(sim.qpos)
    sim.qpos[worlds, qpos + 3 : qpos + 7] = quat.to(sim.qpos)
    sim.qvel[worlds, qvel : qvel + 6] = 0.0


def stand_at_origin(env: Env, worlds: torch.Tensor, yaw: torch.Tensor) -> None:
    """Put the standing robot's base over the origin, turned by `yaw`, at its home height."""
    joint = env.task.robot.base_joint
    qpos = int(env.model.joint(joint).qposadr[0])
    height = env.sim.qpos[worlds, qpos + 2 : qpos + 3].double().cpu()
    position = torch.cat([torch.zeros(len(yaw), 2, dtype=torch.float64), height], dim=1)
    place_free_body(env, joint, worlds, position, yaw_quat(yaw))
