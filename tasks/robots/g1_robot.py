"""Unitree G1 as a high-level robot: delta commands of base velocity and its 14 arm
joints, turned into PD targets by holosoma's frozen locomotion policy.

The paper also commands G1's torso height and pitch. This policy has no input for
either (overriding waist pitch made it fall), so they are not part of G1's action here;
a policy that supports them would add two command entries and nothing else.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from tasks.robots import g1
from tasks.robots.base import CommandLimits, Controller, Robot
from tasks.robots.g1_locomotion import PHYSICS_SUBSTEPS, G1Locomotion

ARM_HOME = g1.DEFAULT_JOINTS[g1.ARMS]
ARM_REACH = 1.0  # rad either side of the default arm pose, within the joint ranges


def _arm_limits() -> tuple[tuple[float, ...], tuple[float, ...]]:
    spec = g1.g1_spec()
    model = spec.compile()
    arm_joints = [model.actuator(i).trnid[0] for i in range(g1.ARMS.start, g1.ARMS.stop)]
    ranges = model.jnt_range[arm_joints]
    lower = np.maximum(ARM_HOME - ARM_REACH, ranges[:, 0])
    upper = np.minimum(ARM_HOME + ARM_REACH, ranges[:, 1])
    return tuple(lower.tolist()), tuple(upper.tolist())


class G1Controller(Controller):
    def __init__(self, model: mujoco.MjModel, nworld: int, device: torch.device, limits: CommandLimits) -> None:
        super().__init__(limits, torch.tensor(ARM_HOME, dtype=torch.float32, device=device), nworld)
        self.locomotion = G1Locomotion(model, nworld, device)

    def targets(self, qpos: torch.Tensor, qvel: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        return self.locomotion(qpos, qvel, command[:, :3], command[:, 3:])

    def recurrent(self) -> list[torch.Tensor]:
        return [self.locomotion.last_action, self.locomotion.phase, self.locomotion.standing]

    def _initial(self, tensor: torch.Tensor) -> torch.Tensor | float:
        return self.locomotion.phase_start if tensor is self.locomotion.phase else 0.0


class G1Robot(Robot):
    name = "g1"
    physics_substeps = PHYSICS_SUBSTEPS
    base_body = "pelvis"
    base_joint = "floating_base_joint"
    low_level_controller = "holosoma PPO locomotion, holosoma-inference==0.1.3 ppo_g1_29dof.onnx"
    hands = ("left_hand", "right_hand")
    arm_actuators = g1.ARMS
    part_groups = {  # noqa: RUF012  (class-level constant)
        "arm": ("subtree:left_shoulder_pitch_link", "subtree:right_shoulder_pitch_link"),
        "legs": ("subtree:left_hip_pitch_link", "subtree:right_hip_pitch_link"),
        "body": ("pelvis", "waist_yaw_link", "waist_roll_link", "torso_link"),
    }

    def __init__(self) -> None:
        lower, upper = _arm_limits()
        self.limits = CommandLimits(
            max_base_velocity=(0.8, 0.4, 1.0),
            max_base_acceleration=(1.0, 1.0, 2.0),
            arm_lower=lower,
            arm_upper=upper,
            max_arm_velocity=2.0,
        )

    def spec(self) -> mujoco.MjSpec:
        spec = g1.g1_spec()
        g1.add_base_sensors(spec)
        return spec

    def home(self, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
        """Default joint angles with the soles on the floor; targets = that pose."""
        data = mujoco.MjData(model)
        data.qpos[7 : 7 + g1.DEFAULT_JOINTS.size] = g1.DEFAULT_JOINTS
        mujoco.mj_kinematics(model, data)
        soles = [i for i in range(model.ngeom) if "foot" in model.geom(i).name]
        data.qpos[2] -= min(data.geom_xpos[i][2] for i in soles) - g1.SOLE_RADIUS
        return data.qpos.copy(), g1.DEFAULT_JOINTS.copy()

    def controller(self, model: mujoco.MjModel, nworld: int, device: torch.device) -> G1Controller:
        return G1Controller(model, nworld, device, self.limits)
