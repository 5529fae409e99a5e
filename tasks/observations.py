"""Observation building blocks shared by the tasks, batched, read from sensors.

Planar quantities are expressed in the robot's heading frame (origin at the base,
x along its yaw), which makes observations invariant to where the episode happens.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from tasks.geometry import rotate_inverse, world_axis, yaw

if TYPE_CHECKING:
    from tasks.env import Env


def heading(env: Env) -> tuple[torch.Tensor, torch.Tensor]:
    """(base planar position (n, 2), base yaw (n,))."""
    return env.sensor("base_pos")[:, :2], yaw(env.sensor("base_quat"))


def to_heading(vectors: torch.Tensor, base_yaw: torch.Tensor) -> torch.Tensor:
    """Rotate (n, 2) world-plane vectors into the heading frame."""
    cos, sin = torch.cos(base_yaw), torch.sin(base_yaw)
    x, y = vectors[:, 0], vectors[:, 1]
    return torch.stack([cos * x + sin * y, -sin * x + cos * y], dim=1)


def relative(env: Env, points: torch.Tensor) -> torch.Tensor:
    """(n, 2) world points as seen from the base, in the heading frame."""
    base, base_yaw = heading(env)
    return to_heading(points[:, :2] - base, base_yaw)


def proprioception(env: Env) -> torch.Tensor:
    """Base velocity and angular velocity in the body frame, gravity in the body frame,
    base height, and the current high-level command (what the delta action moves)."""
    quat = env.sensor("base_quat")
    linear = rotate_inverse(quat, env.sensor("base_linvel"))
    angular = rotate_inverse(quat, env.sensor("base_angvel"))
    gravity = rotate_inverse(quat, -world_axis(2, quat))
    height = env.sensor("base_pos")[:, 2:3]
    return torch.cat([linear, angular, gravity, height, env.controller.command.float()], dim=1)


def object_pose(env: Env, name: str) -> torch.Tensor:
    """Object position from the base (heading frame, + height) and its x and z axes in the
    heading frame: (n, 3 + 3 + 3)."""
    position = env.sensor(f"{name}_pos")
    quat = env.sensor(f"{name}_quat")
    _, base_yaw = heading(env)
    axes = []
    for axis in (0, 2):
        world = _rotate(quat, world_axis(axis, quat))
        axes.append(torch.cat([to_heading(world[:, :2], base_yaw), world[:, 2:3]], dim=1))
    return torch.cat([relative(env, position), position[:, 2:3], *axes], dim=1)


def arm_and_hands(env: Env, name: str) -> torch.Tensor:
    """The arm's joint positions, each hand from the base (heading frame, + height) and
    the object from that hand (heading frame, + height difference): (n, arm joints + 6 per
    hand). The arm lags its command, and under contact it is where the arm really is that
    matters; behaviour cloning of the CPU box dataset's teacher says so: the arm's joints
    with the hand predict the teacher's actions far better than the hand alone or neither
    (docs/BENCHMARKS.md)."""
    arm = env.sim.qpos[:, env.arm_qpos].float()
    _, base_yaw = heading(env)
    target = env.sensor(f"{name}_pos")
    parts = [arm]
    for hand in env.task.robot.hands:
        position = env.sensor(f"{hand}_pos")
        offset = target - position
        parts += [relative(env, position), position[:, 2:3], to_heading(offset[:, :2], base_yaw), offset[:, 2:3]]
    return torch.cat(parts, dim=1)


def object_velocity(env: Env, name: str) -> torch.Tensor:
    _, base_yaw = heading(env)
    velocity = env.sensor(f"{name}_linvel")
    return torch.cat([to_heading(velocity[:, :2], base_yaw), velocity[:, 2:3]], dim=1)


def views_with_velocity(
    env: Env, seen: torch.Tensor, name: str, actor_sees_velocity: bool
) -> tuple[torch.Tensor, torch.Tensor]:
    """The actor's and the critic's observation of an object task: the critic always sees
    the object's velocity (then the randomisation scales), the actor only with its task's
    `actor_sees_*_velocity` switch, so the switch changes the actor's view alone."""
    velocity = object_velocity(env, name)
    actor = torch.cat([seen, velocity], dim=1) if actor_sees_velocity else seen
    return actor, torch.cat([seen, velocity, env.scales], dim=1)


def _rotate(quat: torch.Tensor, vector: torch.Tensor) -> torch.Tensor:
    conjugate = torch.cat([quat[:, :1], -quat[:, 1:]], dim=1)
    return rotate_inverse(conjugate, vector)
