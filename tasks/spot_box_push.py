"""spot_box_push: Spot pushes the box to the goal (the paper's Spot box task).

Everything but the robot is defined in `tasks.box_push`; the paper's intended
behaviour is arm contact (not kicking or body shoves), which the contact mode shows.
"""

from __future__ import annotations

from pydantic import Field

from tasks.base import CrashLimits
from tasks.box_push import BoxPush, BoxPushConfig
from tasks.robots.spot_robot import SpotRobot
from tasks.spot_reach import SPOT_CRASH


class SpotBoxPushConfig(BoxPushConfig):
    crash: CrashLimits = SPOT_CRASH
    time_limit_s: float = Field(default=20.0, gt=0, le=600)


class SpotBoxPush(BoxPush):
    name = "spot_box_push"
    listing_rank = 2
    config_type = SpotBoxPushConfig
    robot_type = SpotRobot


TASK = SpotBoxPush
