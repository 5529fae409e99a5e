"""G1's frozen low-level controller: holosoma's PPO locomotion MLP, batched in torch.

Facts from holosoma-inference 0.1.3 (`config/config_values/`, `policies/base.py`,
`policies/locomotion.py`): the 100-number observation is the terms in alphabetical
order: actions (29, last raw output), base_ang_vel (3, x0.25), command_ang_vel (1),
command_lin_vel (2), cos_phase (2), dof_pos (29, q - default), dof_vel (29, x0.05),
projected_gravity (3), sin_phase (2). The gait phase of the two legs starts at [0, pi],
advances 2 pi * 0.02 per 50 Hz step (1 s period) before each inference, is held at pi
while the command is below 0.01, and restarts at [0, pi] when motion resumes. Targets
are default + 0.25 * clip(output, -100, 100).

Arms. The policy was trained to swing its own arms; to let the high-level command move
them, the policy is shown the arm posture it itself asked for (default + 0.25 * its arm
output, at zero velocity) while the real arms track the high-level arm targets with
stiffer PD and gravity compensation (see `tasks.robots.g1`). Showing it the true arm
state made it fall. The policy has no torso height or pitch input: G1's high-level
action therefore has no torso terms here.

Recurrent state per world: the last raw output, the gait phase and the standing flag.
"""

from __future__ import annotations

import math

import mujoco
import onnx
import torch
from onnx import numpy_helper
from torch import nn

from tasks.assets import asset_path
from tasks.geometry import rotate_inverse
from tasks.robots import g1
from tasks.robots.base import CONTROL_RATE_HZ

OBSERVATION_SIZE = 100
ACTION_SIZE = 29
ACTION_SCALE = 0.25
ACTION_CLIP = 100.0
ANGULAR_VELOCITY_SCALE = 0.25
JOINT_VELOCITY_SCALE = 0.05
GAIT_PERIOD_S = 1.0
PHASE_STEP = 2 * math.pi / (CONTROL_RATE_HZ * GAIT_PERIOD_S)
STANDING_THRESHOLD = 0.01
PHYSICS_SUBSTEPS = 4  # 0.005 s physics, 50 Hz policy


def locomotion_network() -> nn.Sequential:
    """100 -> 512 -> 256 -> 128 -> 29 with ELU, weights read from the pack's ONNX file."""
    graph = onnx.load(str(asset_path(g1.POLICY_PACK, g1.POLICY_ONNX))).graph
    weights = {tensor.name: torch.from_numpy(numpy_helper.to_array(tensor).copy()) for tensor in graph.initializer}
    network = nn.Sequential(
        nn.Linear(OBSERVATION_SIZE, 512), nn.ELU(),
        nn.Linear(512, 256), nn.ELU(),
        nn.Linear(256, 128), nn.ELU(),
        nn.Linear(128, ACTION_SIZE),
    )  # fmt: skip
    prefix = "actor.actor_module.module."
    network.load_state_dict({name.removeprefix(prefix): value for name, value in weights.items()})
    network.requires_grad_(False)
    return network.eval()


class G1Locomotion(nn.Module):
    """Turns [vx, vy, wz] and 14 arm targets into the 29 PD targets of G1's actuators."""

    def __init__(self, model: mujoco.MjModel, nworld: int, device: torch.device) -> None:
        super().__init__()
        self.network = locomotion_network().to(device)
        base = model.joint("floating_base_joint")
        self.base_qpos = int(base.qposadr[0])
        self.base_qvel = int(base.dofadr[0])
        self.joint_qpos = self.base_qpos + 7
        self.joint_qvel = self.base_qvel + 6
        self.register_buffer("default_joints", torch.tensor(g1.DEFAULT_JOINTS, dtype=torch.float32, device=device))
        self.register_buffer("gravity", torch.tensor([0.0, 0.0, -1.0], device=device))
        self.register_buffer("phase_start", torch.tensor([0.0, math.pi], device=device))
        self.last_action = torch.zeros(nworld, ACTION_SIZE, device=device)
        self.phase = self.phase_start.repeat(nworld, 1)
        self.standing = torch.zeros(nworld, dtype=torch.bool, device=device)

    def default_arms(self, nworld: int) -> torch.Tensor:
        return self.default_joints[g1.ARMS].expand(nworld, -1)

    def _advance_phase(self, velocity: torch.Tensor) -> None:
        phase = torch.fmod(self.phase + PHASE_STEP + math.pi, 2 * math.pi) - math.pi
        still = (velocity[:, :2].norm(dim=1) < STANDING_THRESHOLD) & (velocity[:, 2].abs() < STANDING_THRESHOLD)
        resuming = self.standing & ~still
        phase = torch.where(resuming[:, None], self.phase_start.expand_as(phase), phase)
        phase = torch.where(still[:, None], torch.full_like(phase, math.pi), phase)
        self.phase.copy_(phase)
        self.standing.copy_(still)

    def observation(self, qpos: torch.Tensor, qvel: torch.Tensor, velocity: torch.Tensor) -> torch.Tensor:
        """The policy's input at the current state, for a velocity command (n, 3)."""
        qpos = qpos.float()
        qvel = qvel.float()
        quat = qpos[:, self.base_qpos + 3 : self.base_qpos + 7]
        angular = qvel[:, self.base_qvel + 3 : self.base_qvel + 6]  # body frame for a free joint
        joints = qpos[:, self.joint_qpos : self.joint_qpos + ACTION_SIZE] - self.default_joints
        velocities = qvel[:, self.joint_qvel : self.joint_qvel + ACTION_SIZE].clone()
        # The policy sees the arm posture it asked for, not the one the arms were sent to.
        joints[:, g1.ARMS] = ACTION_SCALE * self.last_action[:, g1.ARMS]
        velocities[:, g1.ARMS] = 0.0
        velocity = velocity.float()
        return torch.cat(
            [
                self.last_action,
                ANGULAR_VELOCITY_SCALE * angular,
                velocity[:, 2:3],
                velocity[:, :2],
                torch.cos(self.phase),
                joints,
                JOINT_VELOCITY_SCALE * velocities,
                rotate_inverse(quat, self.gravity.expand(quat.shape[0], 3)),
                torch.sin(self.phase),
            ],
            dim=1,
        )

    @torch.no_grad()
    def forward(
        self, qpos: torch.Tensor, qvel: torch.Tensor, velocity: torch.Tensor, arms: torch.Tensor
    ) -> torch.Tensor:
        """One 50 Hz step: (n, 29) targets to hold for PHYSICS_SUBSTEPS; updates the state."""
        self._advance_phase(velocity)
        action = self.network(self.observation(qpos, qvel, velocity)).clamp(-ACTION_CLIP, ACTION_CLIP)
        self.last_action.copy_(action)
        targets = self.default_joints + ACTION_SCALE * action
        targets[:, g1.ARMS] = arms.float()
        return targets

    def reset(self, worlds: torch.Tensor | None = None) -> None:
        index = slice(None) if worlds is None else worlds
        self.last_action[index] = 0.0
        self.phase[index] = self.phase_start
        self.standing[index] = False
