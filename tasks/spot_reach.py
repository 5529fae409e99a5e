"""spot_reach: walk Spot's base to a goal on the floor.

Start: Spot standing at the origin, heading drawn from `start_yaw_rad`. Goal: a floor
point at `goal_distance_m` in direction `goal_bearing_rad`. Success: the base site
within `success_radius_m` of the goal (planar). Crash: the base site below 0.3 m or
tilted past 0.8 rad. No object, so no randomisation and contact mode is always NONE.
Actor observation: proprioception (incl. the command) and the goal from the base in
the heading frame. Critic: the same, exact.
"""

from __future__ import annotations

import math

import mujoco
import torch
from pydantic import Field

from tasks.base import CrashLimits, Range, Task, TaskConfig
from tasks.env import Env
from tasks.observations import proprioception, relative
from tasks.placement import stand_at_origin
from tasks.robots.spot_robot import SpotRobot

SPOT_CRASH = CrashLimits(min_base_height_m=0.3, max_tilt_rad=0.8)


class SpotReachConfig(TaskConfig):
    time_limit_s: float = Field(default=10.0, gt=0, le=600)
    crash: CrashLimits = SPOT_CRASH
    start_yaw_rad: Range = Range(low=-math.pi, high=math.pi)
    goal_distance_m: Range = Range(low=1.0, high=3.0)
    goal_bearing_rad: Range = Range(low=-math.pi, high=math.pi)
    success_radius_m: float = Field(default=0.15, gt=0, le=1.0)


class SpotReach(Task):
    name = "spot_reach"
    listing_rank = 1
    config_type = SpotReachConfig
    robot_type = SpotRobot
    config: SpotReachConfig

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        pass  # only the floor and the goal, which is a point, not a body

    def sample_episode(self, env: Env, worlds: torch.Tensor) -> None:
        n, generator, config = worlds.numel(), env.generator, self.config
        stand_at_origin(env, worlds, config.start_yaw_rad.sample(n, generator))
        distance = config.goal_distance_m.sample(n, generator)
        bearing = config.goal_bearing_rad.sample(n, generator)
        goal = torch.stack([distance * torch.cos(bearing), distance * torch.sin(bearing), torch.zeros(n)], dim=1)
        env.goal[worlds] = goal.to(env.goal)

    def success(self, env: Env) -> torch.Tensor:
        distance = (env.sensor("base_pos")[:, :2] - env.goal[:, :2]).norm(dim=1)
        return distance < self.config.success_radius_m

    def observe(self, env: Env) -> tuple[torch.Tensor, torch.Tensor]:
        observation = torch.cat([proprioception(env), relative(env, env.goal)], dim=1)
        return observation, observation


TASK = SpotReach
