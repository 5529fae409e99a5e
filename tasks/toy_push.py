"""toy_push: a planar pusher moves a puck to a goal. Small, fast, solvable on a CPU.

It exercises everything a legged task does (delta actions, sparse reward, success,
crash, randomisation, contact modes, asymmetric observations) with a 2-number action
and 10-ish-number observations, so CI can plan, collect, train and export on it in
minutes. Start: pusher near the origin, puck `puck_distance_m` ahead, goal
`goal_distance_m` beyond the puck. Success: puck within `success_radius_m` of the goal.
Crash: the pusher leaves the arena (|x| or |y| > `arena_half_size_m`).
"""

from __future__ import annotations

import mujoco
import torch
from pydantic import Field

from tasks.base import ContactMode, CrashLimits, Range, Task, TaskConfig
from tasks.env import Env
from tasks.placement import place_free_body
from tasks.robots.pusher import PlanarPusher
from tasks.sensors import add_frame_sensors

PUCK_RADIUS = 0.06
PUCK_HEIGHT = 0.03
PUCK_MASS = 0.2


class ToyPushConfig(TaskConfig):
    time_limit_s: float = Field(default=2.0, gt=0, le=600)
    crash: CrashLimits = CrashLimits(min_base_height_m=0.0, max_tilt_rad=3.14)
    observation_noise: float = Field(default=0.005, ge=0, le=1)
    start_offset_m: Range = Range(low=-0.05, high=0.05)
    puck_distance_m: Range = Range(low=0.14, high=0.2)
    puck_lateral_m: Range = Range(low=-0.06, high=0.06)
    goal_distance_m: Range = Range(low=0.12, high=0.2)
    goal_lateral_m: Range = Range(low=-0.08, high=0.08)
    success_radius_m: float = Field(default=0.05, gt=0, le=0.5)
    arena_half_size_m: float = Field(default=1.0, gt=0.2, le=3.0)


class ToyPush(Task):
    name = "toy_push"
    listing_rank = 0
    config_type = ToyPushConfig
    robot_type = PlanarPusher
    config: ToyPushConfig
    object_body = "puck"
    intended_mode = ContactMode.ARM  # the pusher is the robot's one ("arm") part group

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        body = spec.worldbody.add_body(name="puck", pos=[0.3, 0, PUCK_HEIGHT / 2])
        body.add_freejoint(name="puck_joint")
        body.add_geom(
            name="puck_geom",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[PUCK_RADIUS, PUCK_HEIGHT / 2, 0],
            mass=PUCK_MASS,
            friction=[0.3, 0.005, 0.0001],
            rgba=[0.9, 0.4, 0.1, 1],
        )
        body.add_site(name="puck_site")
        add_frame_sensors(spec, "puck", "puck_site", ("pos", "linvel"))

    def sample_episode(self, env: Env, worlds: torch.Tensor) -> None:
        n, generator, config = worlds.numel(), env.generator, self.config
        start = torch.stack([config.start_offset_m.sample(n, generator), config.start_offset_m.sample(n, generator)], 1)
        env.sim.qpos[worlds, 0:2] = start.to(env.sim.qpos)
        env.sim.qvel[worlds, 0:2] = 0.0
        height = PUCK_HEIGHT / 2 * env.scales[worlds, 1].double().cpu()
        puck = torch.stack(
            [config.puck_distance_m.sample(n, generator), config.puck_lateral_m.sample(n, generator), height], 1
        )
        identity = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64).expand(n, 4)
        place_free_body(env, "puck_joint", worlds, puck, identity)
        goal = puck.clone()
        goal[:, 0] += config.goal_distance_m.sample(n, generator)
        goal[:, 1] += config.goal_lateral_m.sample(n, generator)
        goal[:, 2] = 0.0
        env.goal[worlds] = goal.to(env.goal)

    def success(self, env: Env) -> torch.Tensor:
        return (env.sensor("puck_pos")[:, :2] - env.goal[:, :2]).norm(dim=1) < self.config.success_radius_m

    def crashed(self, env: Env) -> torch.Tensor:
        return env.sensor("base_pos")[:, :2].abs().amax(dim=1) > self.config.arena_half_size_m

    def observe(self, env: Env) -> tuple[torch.Tensor, torch.Tensor]:
        pusher = env.sensor("base_pos")[:, :2]
        puck = env.sensor("puck_pos")[:, :2]
        goal = env.goal[:, :2]
        velocity = env.sensor("base_linvel")[:, :2]
        actor = torch.cat([puck - pusher, goal - puck, velocity, env.controller.command.float()], dim=1)
        critic = torch.cat([actor, env.sensor("puck_linvel")[:, :2], env.scales], dim=1)
        return actor, critic


TASK = ToyPush
