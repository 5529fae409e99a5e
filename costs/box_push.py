"""The dense cost shared by the box-pushing tasks (`costs/spot_box_push.py`,
`costs/g1_box_push.py`, which set the stand-off): the box to the goal, the hand(s) to the face
of the box opposite the goal, the base to a stand-off point behind the box, no body
shoves. The hand term is what makes the planner push with the arm, the single contact
mode the paper asks for; where it is not enough (G1 walks the box along with its legs),
the limb-contact term penalises leg and body contact directly."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import torch
from pydantic import Field

from costs.base import CostModel
from costs.common import base_speed, behind, heading_error, limb_contact, push_direction, tilt
from costs.norms import barrier, l2, smooth_abs
from tasks.objects import BOX_SIZE

if TYPE_CHECKING:
    from tasks.env import Env


class BoxPushCost(CostModel):
    standoff_m: ClassVar[float]
    mode_terms = ("hand_to_push_point", "body_clearance", "limb_contact")
    """How far behind the box centre (m) the base stands to push; nearer is a body shove."""
    box_to_goal: float = Field(default=10.0, ge=0, le=30, description="box centre to goal, planar (m)")
    hand_to_push_point: float = Field(
        default=4.0, ge=0, le=20, description="hand(s) to the box face away from the goal"
    )
    base_to_approach: float = Field(default=1.0, ge=0, le=10, description="base to the stand-off point behind the box")
    heading: float = Field(default=0.5, ge=0, le=10, description="1 - cos(heading error to the box)")
    body_clearance: float = Field(default=5.0, ge=0, le=50, description="base closer to the box than the stand-off")
    speed: float = Field(default=0.05, ge=0, le=2, description="squared commanded base velocity")
    upright: float = Field(default=5.0, ge=0, le=50, description="torso tilt, 1 - cos")
    limb_contact: float = Field(
        default=0.0, ge=0, le=50, description="legs or body touching the box (count of the two groups)"
    )

    def terms(self, env: Env) -> torch.Tensor:
        box = env.sensor("box_pos")
        direction = push_direction(box, env.goal)
        push_point = behind(box, direction, BOX_SIZE / 2 + 0.03, box[:, 2])
        approach = behind(box, direction, self.standoff_m, 0.0)
        base = env.sensor("base_pos")
        robot_hands = env.task.robot.hands
        hands = sum(l2(env.sensor(f"{hand}_pos") - push_point) for hand in robot_hands) / len(robot_hands)
        clearance = barrier(-(base[:, :2] - box[:, :2]).norm(dim=1), -(self.standoff_m - 0.2))
        return torch.stack(
            [
                smooth_abs(box[:, :2] - env.goal[:, :2]),
                hands,
                smooth_abs(base[:, :2] - approach[:, :2]),
                heading_error(env, box),
                clearance,
                base_speed(env),
                tilt(env),
                limb_contact(env),
            ],
            dim=1,
        )
