"""Dense cost of spot_reach: base to goal, facing it, gently, upright."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from pydantic import Field

from costs.base import CostModel
from costs.common import arm_posture, base_speed, heading_error, tilt
from costs.norms import smooth_abs

if TYPE_CHECKING:
    from tasks.env import Env


class SpotReachCost(CostModel):
    task = "spot_reach"
    base_to_goal: float = Field(default=5.0, ge=0, le=20, description="base to goal, planar (m)")
    heading: float = Field(default=0.5, ge=0, le=10, description="1 - cos(heading error to the goal)")
    speed: float = Field(default=0.05, ge=0, le=2, description="squared commanded base velocity")
    arm_posture: float = Field(default=0.1, ge=0, le=5, description="arm targets away from the ready pose")
    upright: float = Field(default=5.0, ge=0, le=50, description="torso tilt, 1 - cos")

    def terms(self, env: Env) -> torch.Tensor:
        return torch.stack(
            [
                smooth_abs(env.sensor("base_pos")[:, :2] - env.goal[:, :2]),
                heading_error(env, env.goal),
                base_speed(env),
                arm_posture(env),
                tilt(env),
            ],
            dim=1,
        )


COST_MODEL = SpotReachCost
