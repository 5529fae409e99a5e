"""g1_box_push: the Unitree G1 humanoid pushes the box to the goal with its hands.

Everything but the robot is defined in `tasks.box_push`. The box starts closer than for
Spot (G1 walks at about 0.4 m/s). G1's torso height and pitch are not commanded: its
locomotion policy has no input for them (see `tasks.robots.g1_robot`).
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from tasks.base import CrashLimits, Range
from tasks.box_push import BoxPush, BoxPushConfig
from tasks.robots.g1_robot import G1Robot


class G1BoxPushConfig(BoxPushConfig):
    crash: CrashLimits = CrashLimits(min_base_height_m=0.45, max_tilt_rad=0.8)
    time_limit_s: float = Field(default=20.0, gt=0, le=600)
    box_distance_m: Range = Range(low=0.7, high=1.0)


class G1BoxPush(BoxPush):
    name = "g1_box_push"
    listing_rank = 5
    config_type = G1BoxPushConfig
    robot_type = G1Robot
    # The paper's G1 settings: a faster critic and a stronger action penalty for the humanoid.
    training_overrides: ClassVar[dict[str, object]] = {"critic_lr": 5e-4, "action_regularization": 8e-4}


TASK = G1BoxPush
