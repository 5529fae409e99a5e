"""Box pushing, shared by spot_box_push and g1_box_push: the robot pushes a 0.5 m,
1.2 kg box until its centre is within `success_radius_m` of a goal on the floor.

Start: the robot standing at the origin facing +x (heading noise `start_yaw_rad`), the
box at `box_distance_m` in direction `box_bearing_rad`, turned by `box_yaw_rad`. Goal:
`goal_distance_m` beyond the box, in direction `goal_bearing_rad` (relative to +x).
Randomised per episode: box mass, size and friction (config.randomization).
Actor observation: proprioception, box pose from the base, goal from the base and from
the box (heading frame), the arm's joints and the hand(s) against the box, and with
`actor_sees_box_velocity` the box's velocity. Critic, whatever the switch: the default
actor observation, exact, then the box velocity and the randomisation scales. Contact mode: which of
arm, legs, body touches the box.
"""

from __future__ import annotations

from typing import ClassVar

import mujoco
import torch
from pydantic import Field

from tasks import objects
from tasks.base import ContactMode, Range, Task, TaskConfig
from tasks.env import Env
from tasks.observations import (
    arm_and_hands,
    heading,
    object_pose,
    proprioception,
    relative,
    to_heading,
    views_with_velocity,
)
from tasks.placement import place_free_body, stand_at_origin, yaw_quat


class BoxPushConfig(TaskConfig):
    time_limit_s: float = Field(default=20.0, gt=0, le=600)
    start_yaw_rad: Range = Range(low=-0.3, high=0.3)
    box_distance_m: Range = Range(low=1.0, high=1.5)
    box_bearing_rad: Range = Range(low=-0.5, high=0.5)
    box_yaw_rad: Range = Range(low=-0.8, high=0.8)
    goal_distance_m: Range = Range(low=1.0, high=2.0)
    goal_bearing_rad: Range = Range(low=-0.8, high=0.8)
    success_radius_m: float = Field(default=0.15, gt=0, le=1.0)
    actor_view_fields: ClassVar[frozenset[str]] = frozenset({"actor_sees_box_velocity"})
    actor_sees_box_velocity: bool = Field(
        default=False,
        description="the actor also observes the box's velocity (heading frame), as the critic does; off: "
        "the task's default actor observation. Without it a box still sliding towards the goal and one "
        "stopped short of it look alike to the actor",
    )


class BoxPush(Task):
    config: BoxPushConfig
    object_body = "box"
    intended_mode = ContactMode.ARM  # the hand(s), not kicks or body shoves

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        objects.add_box(spec, (1.5, 0.0))

    def sample_episode(self, env: Env, worlds: torch.Tensor) -> None:
        n, generator, config = worlds.numel(), env.generator, self.config
        stand_at_origin(env, worlds, config.start_yaw_rad.sample(n, generator))
        distance = config.box_distance_m.sample(n, generator)
        bearing = config.box_bearing_rad.sample(n, generator)
        half = objects.BOX_SIZE / 2 * env.scales[worlds, 1].double().cpu()
        box = torch.stack([distance * torch.cos(bearing), distance * torch.sin(bearing), half], dim=1)
        place_free_body(env, "box_joint", worlds, box, yaw_quat(config.box_yaw_rad.sample(n, generator)))
        reach = config.goal_distance_m.sample(n, generator)
        direction = config.goal_bearing_rad.sample(n, generator)
        goal = box.clone()
        goal[:, 0] += reach * torch.cos(direction)
        goal[:, 1] += reach * torch.sin(direction)
        goal[:, 2] = 0.0
        env.goal[worlds] = goal.to(env.goal)

    def success(self, env: Env) -> torch.Tensor:
        distance = (env.sensor("box_pos")[:, :2] - env.goal[:, :2]).norm(dim=1)
        return distance < self.config.success_radius_m

    def observe(self, env: Env) -> tuple[torch.Tensor, torch.Tensor]:
        _, base_yaw = heading(env)
        box_to_goal = to_heading(env.goal[:, :2] - env.sensor("box_pos")[:, :2], base_yaw)
        seen = torch.cat(
            [
                proprioception(env),
                object_pose(env, "box"),
                relative(env, env.goal),
                box_to_goal,
                arm_and_hands(env, "box"),
            ],
            dim=1,
        )
        return views_with_velocity(env, seen, "box", self.config.actor_sees_box_velocity)
