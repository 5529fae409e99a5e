"""What the two tire tasks share: the tire (r 0.33 m, width 0.34 m, 14.3 kg, a ring of
box segments), its uprightness, and its observation.

The tire's ring axis is its local z. "Upright" means that axis lies within
`upright_tolerance_rad` of horizontal and the centre is at least `min_upright_height_m`
above the floor. Randomised per episode: mass and friction. Size is not randomised by
default: scaling the segments' geom sizes would open gaps in the ring (it would need
per-world segment positions, which the simulator seam does not expose yet).
Actor observation: proprioception, the tire's pose and the goal from the base, the arm's
joints and the hand against the tire, and with `actor_sees_tire_velocity` the tire's
velocity. Critic, whatever the switch: the default actor observation, then the tire's
velocity and the randomisation scales.
"""

from __future__ import annotations

import math
from typing import ClassVar

import torch
from pydantic import Field

from tasks.base import ContactMode, CrashLimits, Randomization, Range, Task, TaskConfig
from tasks.env import Env
from tasks.geometry import z_axis_up
from tasks.observations import arm_and_hands, object_pose, proprioception, relative, views_with_velocity
from tasks.spot_reach import SPOT_CRASH

TIRE_RANDOMIZATION = Randomization(size_scale=Range(low=1.0, high=1.0))


class TireConfig(TaskConfig):
    crash: CrashLimits = SPOT_CRASH
    randomization: Randomization = TIRE_RANDOMIZATION
    upright_tolerance_rad: float = Field(default=math.radians(20), gt=0, lt=math.pi / 2)
    min_upright_height_m: float = Field(default=0.25, gt=0, le=0.33)
    actor_view_fields: ClassVar[frozenset[str]] = frozenset({"actor_sees_tire_velocity"})
    actor_sees_tire_velocity: bool = Field(
        default=False,
        description="the actor also observes the tire's velocity (heading frame), as the critic does; off: "
        "the task's default actor observation. Without it a tire rolling towards the goal and one standing "
        "still look alike to the actor, which then cannot judge when to stop pushing",
    )


class TireTask(Task):
    config: TireConfig
    object_body = "tire"
    intended_mode = ContactMode.ARM  # the paper's Spot tasks: arm contact

    def upright(self, env: Env) -> torch.Tensor:
        axis_z = z_axis_up(env.sensor("tire_quat"))  # the ring axis is the tire's local z
        level = axis_z.abs() < math.sin(self.config.upright_tolerance_rad)
        return level & (env.sensor("tire_pos")[:, 2] > self.config.min_upright_height_m)

    def observe(self, env: Env) -> tuple[torch.Tensor, torch.Tensor]:
        seen = torch.cat(
            [proprioception(env), object_pose(env, "tire"), relative(env, env.goal), arm_and_hands(env, "tire")],
            dim=1,
        )
        return views_with_velocity(env, seen, "tire", self.config.actor_sees_tire_velocity)


def polar(distance: torch.Tensor, bearing: torch.Tensor, height: torch.Tensor | float) -> torch.Tensor:
    height = torch.as_tensor(height, dtype=distance.dtype).expand_as(distance)
    return torch.stack([distance * torch.cos(bearing), distance * torch.sin(bearing), height], dim=1)
