"""spot_tire_upright: Spot stands a tire up from lying flat.

Start: Spot at the origin facing +x (heading noise), the tire lying flat (axis
vertical) at `tire_distance_m` in direction `tire_bearing_rad`. Success: the tire is
upright (`tasks.tire`). There is no goal position; the goal is set to the tire's start
so the observation layout matches the other tire task. Crash, reward and observation
as in `tasks.tire`.
"""

from __future__ import annotations

import mujoco
import torch
from pydantic import Field

from tasks import objects
from tasks.base import Range
from tasks.env import Env
from tasks.placement import place_free_body, stand_at_origin, yaw_quat
from tasks.robots.spot_robot import SpotRobot
from tasks.tire import TireConfig, TireTask, polar


class SpotTireUprightConfig(TireConfig):
    time_limit_s: float = Field(default=20.0, gt=0, le=600)
    start_yaw_rad: Range = Range(low=-0.3, high=0.3)
    tire_distance_m: Range = Range(low=0.9, high=1.2)
    tire_bearing_rad: Range = Range(low=-0.3, high=0.3)


class SpotTireUpright(TireTask):
    name = "spot_tire_upright"
    listing_rank = 3
    config_type = SpotTireUprightConfig
    robot_type = SpotRobot
    config: SpotTireUprightConfig

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        objects.add_tire(spec, (1.5, 0.0), upright=False)

    def sample_episode(self, env: Env, worlds: torch.Tensor) -> None:
        n, generator, config = worlds.numel(), env.generator, self.config
        stand_at_origin(env, worlds, config.start_yaw_rad.sample(n, generator))
        tire = polar(
            config.tire_distance_m.sample(n, generator),
            config.tire_bearing_rad.sample(n, generator),
            objects.TIRE_WIDTH / 2,
        )
        place_free_body(env, "tire_joint", worlds, tire, yaw_quat(torch.zeros(n, dtype=torch.float64)))
        env.goal[worlds] = tire.to(env.goal)

    def success(self, env: Env) -> torch.Tensor:
        return self.upright(env)


TASK = SpotTireUpright
