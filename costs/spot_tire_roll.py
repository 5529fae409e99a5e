"""Dense cost of spot_tire_roll: the tire to the goal and upright, the gripper to the tread
behind it, the base to a stand-off point behind it."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from pydantic import Field

from costs.base import CostModel
from costs.common import base_speed, behind, heading_error, push_direction, tilt
from costs.norms import l2, smooth_abs
from tasks.geometry import z_axis_up
from tasks.objects import TIRE_RADIUS

if TYPE_CHECKING:
    from tasks.env import Env

STANDOFF_M = 0.9


class SpotTireRollCost(CostModel):
    task = "spot_tire_roll"
    mode_terms = ("gripper_to_push_point",)
    tire_to_goal: float = Field(default=10.0, ge=0, le=30, description="tire centre to goal, planar (m)")
    flatness: float = Field(default=10.0, ge=0, le=30, description="|world z of the ring axis|: 0 when upright")
    gripper_to_push_point: float = Field(default=4.0, ge=0, le=20, description="gripper to the tread behind the tire")
    base_to_approach: float = Field(default=1.0, ge=0, le=10, description="base to the stand-off point behind the tire")
    heading: float = Field(default=0.5, ge=0, le=10, description="1 - cos(heading error to the tire)")
    speed: float = Field(default=0.05, ge=0, le=2, description="squared commanded base velocity")
    upright: float = Field(default=5.0, ge=0, le=50, description="torso tilt, 1 - cos")

    def terms(self, env: Env) -> torch.Tensor:
        tire = env.sensor("tire_pos")
        direction = push_direction(tire, env.goal)
        push_point = behind(tire, direction, TIRE_RADIUS * 0.7, tire[:, 2] + 0.15)
        approach = behind(tire, direction, STANDOFF_M, 0.0)
        base = env.sensor("base_pos")
        return torch.stack(
            [
                smooth_abs(tire[:, :2] - env.goal[:, :2]),
                z_axis_up(env.sensor("tire_quat")).abs(),
                l2(env.sensor("gripper_pos") - push_point),
                smooth_abs(base[:, :2] - approach[:, :2]),
                heading_error(env, tire),
                base_speed(env),
                tilt(env),
            ],
            dim=1,
        )


COST_MODEL = SpotTireRollCost
