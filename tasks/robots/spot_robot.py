"""Spot with arm as a high-level robot: delta commands of base velocity and 6 arm joints,
turned into actuator targets by the frozen RAI locomotion policy. Torso height and pitch
stay fixed (the paper does not command them on Spot); the gripper stays closed."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import torch

from tasks.robots import spot
from tasks.robots.base import CommandLimits, Controller, Robot
from tasks.robots.spot_locomotion import PHYSICS_SUBSTEPS, SpotLocomotion

ARM_HOME = spot.ARM_READY[:6]
# judo's soft arm limits around the unstowed pose.
ARM_LOWER = ARM_HOME - np.array([1.0, 1.0, 0.8, math.pi / 2, 0.7, math.pi / 4])
ARM_UPPER = ARM_HOME + np.array([1.0, 0.8, 0.6, math.pi / 2, 0.9, math.pi / 4])
GRIPPER_CLOSED = 0.0

SPOT_LIMITS = CommandLimits(
    max_base_velocity=(0.7, 0.7, 0.7),
    max_base_acceleration=(1.5, 1.5, 2.0),
    arm_lower=tuple(ARM_LOWER.tolist()),
    arm_upper=tuple(ARM_UPPER.tolist()),
    max_arm_velocity=2.0,
)


class SpotController(Controller):
    def __init__(self, model: mujoco.MjModel, nworld: int, device: torch.device) -> None:
        super().__init__(SPOT_LIMITS, torch.tensor(ARM_HOME, dtype=torch.float32, device=device), nworld)
        self.locomotion = SpotLocomotion(model, nworld, device)

    def targets(self, qpos: torch.Tensor, qvel: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        gripper = torch.full_like(command[:, :1], GRIPPER_CLOSED)
        arm = torch.cat([command[:, 3:], gripper], dim=1)
        return self.locomotion(qpos, qvel, self.locomotion.command(command[:, :3], arm))

    def recurrent(self) -> list[torch.Tensor]:
        return [self.locomotion.last_action]


class SpotRobot(Robot):
    name = "spot"
    physics_substeps = PHYSICS_SUBSTEPS
    limits = SPOT_LIMITS
    base_body = "body"
    base_joint = "base"
    low_level_controller = "RAI Spot locomotion MLP, judo-rai==0.1.0 judo/models/policies/spot_locomotion.pt"
    hands = ("gripper",)
    arm_actuators = slice(12, 18)  # after the 12 leg actuators; the gripper's (18) stays closed
    part_groups = {  # noqa: RUF012  (class-level constant)
        "arm": ("subtree:arm_link_sh0",),
        "legs": tuple(f"subtree:{leg}_hip" for leg in ("front_left", "front_right", "rear_left", "rear_right")),
        "body": ("body",),
    }

    def spec(self) -> mujoco.MjSpec:
        spec = spot.spot_spec()
        spot.add_base_sensors(spec)
        return spec

    def home(self, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
        """Standing on its feet in the policy's default stance; targets = that stance."""
        data = mujoco.MjData(model)
        joints = spot.home_joint_positions()
        data.qpos[7 : 7 + joints.size] = joints
        mujoco.mj_kinematics(model, data)
        lowest = min(data.site(name).xpos[2] for name in spot.FOOT_SITES)
        data.qpos[2] -= lowest - spot.FOOT_RADIUS
        return data.qpos.copy(), joints

    def controller(self, model: mujoco.MjModel, nworld: int, device: torch.device) -> SpotController:
        return SpotController(model, nworld, device)
