"""spot_tire_roll: Spot rolls an upright tire to a goal on the floor.

Start: Spot at the origin facing +x, the tire upright (axis horizontal, across the
rolling direction) at `tire_distance_m` ahead, turned by `tire_yaw_rad`. Goal:
`goal_distance_m` beyond the tire in direction `goal_bearing_rad`. Success: the tire's
centre within `success_radius_m` of the goal (planar) while upright (`tasks.tire`).
"""

from __future__ import annotations

import math

import mujoco
import torch
from pydantic import Field

from tasks import objects
from tasks.base import Range
from tasks.env import Env
from tasks.placement import place_free_body, stand_at_origin, tilt_quat
from tasks.robots.spot_robot import SpotRobot
from tasks.tire import TireConfig, TireTask, polar


class SpotTireRollConfig(TireConfig):
    time_limit_s: float = Field(default=30.0, gt=0, le=600)
    start_yaw_rad: Range = Range(low=-0.3, high=0.3)
    tire_distance_m: Range = Range(low=0.9, high=1.2)
    tire_yaw_rad: Range = Range(low=-0.3, high=0.3)
    goal_distance_m: Range = Range(low=1.5, high=3.0)
    goal_bearing_rad: Range = Range(low=-0.5, high=0.5)
    success_radius_m: float = Field(default=0.3, gt=0, le=1.0)


class SpotTireRoll(TireTask):
    name = "spot_tire_roll"
    listing_rank = 4
    config_type = SpotTireRollConfig
    robot_type = SpotRobot
    config: SpotTireRollConfig

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        objects.add_tire(spec, (1.5, 0.0), upright=True)

    def sample_episode(self, env: Env, worlds: torch.Tensor) -> None:
        n, generator, config = worlds.numel(), env.generator, self.config
        stand_at_origin(env, worlds, config.start_yaw_rad.sample(n, generator))
        tire = polar(
            config.tire_distance_m.sample(n, generator), torch.zeros(n, dtype=torch.float64), objects.TIRE_RADIUS
        )
        # Stand the ring up (axis onto the heading's y), so it rolls along the heading.
        quat = tilt_quat(config.tire_yaw_rad.sample(n, generator), math.pi / 2)
        place_free_body(env, "tire_joint", worlds, tire, quat)
        goal = tire.clone()
        goal[:, :2] += polar(
            config.goal_distance_m.sample(n, generator), config.goal_bearing_rad.sample(n, generator), 0.0
        )[:, :2]
        goal[:, 2] = 0.0
        env.goal[worlds] = goal.to(env.goal)

    def success(self, env: Env) -> torch.Tensor:
        distance = (env.sensor("tire_pos")[:, :2] - env.goal[:, :2]).norm(dim=1)
        return (distance < self.config.success_radius_m) & self.upright(env)


TASK = SpotTireRoll
