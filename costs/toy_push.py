"""Dense cost of toy_push: the puck to the goal, the pusher to the spot behind the puck."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from pydantic import Field

from costs.base import CostModel
from costs.common import base_speed, behind, push_direction
from costs.norms import l2, smooth_abs
from tasks.robots.pusher import PUSHER_RADIUS
from tasks.toy_push import PUCK_RADIUS

if TYPE_CHECKING:
    from tasks.env import Env


class ToyPushCost(CostModel):
    task = "toy_push"
    mode_terms = ("pusher_behind_puck",)
    puck_to_goal: float = Field(default=5.0, ge=0, le=20, description="puck centre to goal (m)")
    pusher_behind_puck: float = Field(default=2.0, ge=0, le=20, description="pusher to the point behind the puck")
    effort: float = Field(default=0.05, ge=0, le=2, description="squared commanded velocity")

    def terms(self, env: Env) -> torch.Tensor:
        puck = env.sensor("puck_pos")
        direction = push_direction(puck, env.goal)
        contact_point = behind(puck, direction, PUCK_RADIUS + PUSHER_RADIUS, 0.0)
        pusher = env.sensor("base_pos")
        return torch.stack(
            [
                smooth_abs(puck[:, :2] - env.goal[:, :2]),
                l2(pusher[:, :2] - contact_point[:, :2]),
                base_speed(env),
            ],
            dim=1,
        )


COST_MODEL = ToyPushCost
