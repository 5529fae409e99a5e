"""Spot's frozen low-level controller: RAI's locomotion MLP, batched over worlds in torch.

Facts from judo's C++ `System::setObservation` / `policyInference` (judo-rai 0.1.0):
the 84-number observation is base linear velocity in the body frame (3), base angular
velocity (3, the free joint's body-frame qvel), gravity in the body frame (3), the
25-number command [vx, vy, wz, 7 arm targets, 12 leg overrides, torso roll, pitch,
height], joint positions minus the policy's default offsets (19) and joint velocities
(19), both in the policy's ("isaac") joint order, and the previous raw output (12).
Leg targets are default + 0.2 * output, mapped back to MuJoCo order; arm and gripper
targets are the commanded ones. The policy runs at 50 Hz and its targets are held for
2 physics steps of 0.01 s. The previous raw output is this controller's recurrent
state: it belongs to a world's state as much as qpos does, so tiling copies it too.
"""

from __future__ import annotations

import mujoco
import torch
from torch import nn

from tasks.assets import asset_path
from tasks.geometry import rotate_inverse
from tasks.robots import spot

WEIGHTS = "judo/models/policies/spot_locomotion.pt"
ONNX = "judo/models/policies/spot_locomotion.onnx"
OBSERVATION_SIZE = 84
COMMAND_SIZE = 25
ACTION_SCALE = 0.2
PHYSICS_SUBSTEPS = 2
# Joint offsets the policy was trained around, MuJoCo order: legs (fl, fr, hl, hr), arm, gripper.
DEFAULT_JOINTS = (0.12, 0.5, -1.0, -0.12, 0.5, -1.0, 0.12, 0.5, -1.0, -0.12, 0.5, -1.0,
                  0.0, -0.9, 1.8, 0.0, -0.9, 0.0, -1.54)  # fmt: skip
# policy_order[i] = MuJoCo index of the policy's i-th joint (arm_sh0, the four hx, arm_sh1, ...).
POLICY_ORDER = (12, 0, 3, 6, 9, 13, 1, 4, 7, 10, 14, 2, 5, 8, 11, 15, 16, 17, 18)
# The policy's 12 leg outputs are grouped by joint (4 hx, 4 hy, 4 kn); this regroups by leg.
LEG_OUTPUT_TO_MUJOCO = (0, 4, 8, 1, 5, 9, 2, 6, 10, 3, 7, 11)
TORSO_HEIGHT = 0.52
COMMAND_BASE = slice(0, 3)
COMMAND_ARM = slice(3, 10)
COMMAND_LEGS = slice(10, 22)
COMMAND_TORSO = slice(22, 25)


def locomotion_network() -> nn.Sequential:
    """84 -> 512 -> 256 -> 128 -> 12 with ELU, weights from the pack's state_dict."""
    network = nn.Sequential(
        nn.Linear(OBSERVATION_SIZE, 512), nn.ELU(),
        nn.Linear(512, 256), nn.ELU(),
        nn.Linear(256, 128), nn.ELU(),
        nn.Linear(128, 12),
    )  # fmt: skip
    state = torch.load(asset_path(spot.PACK, WEIGHTS), map_location="cpu", weights_only=True)
    network.load_state_dict(state)
    network.requires_grad_(False)
    return network.eval()


class SpotLocomotion(nn.Module):
    """Turns the 25-number command into the 19 position targets of Spot's actuators."""

    def __init__(self, model: mujoco.MjModel, nworld: int, device: torch.device) -> None:
        super().__init__()
        self.network = locomotion_network().to(device)
        base = model.joint("base")
        first_leg = model.joint(spot.LEG_JOINTS[0])
        self.base_qpos = int(base.qposadr[0])
        self.base_qvel = int(base.dofadr[0])
        self.joint_qpos = int(first_leg.qposadr[0])
        self.joint_qvel = int(first_leg.dofadr[0])
        self.register_buffer("default_joints", torch.tensor(DEFAULT_JOINTS, device=device))
        self.register_buffer("policy_order", torch.tensor(POLICY_ORDER, device=device))
        self.register_buffer("leg_order", torch.tensor(LEG_OUTPUT_TO_MUJOCO, device=device))
        self.register_buffer("gravity", torch.tensor([0.0, 0.0, -1.0], device=device))
        self.last_action = torch.zeros(nworld, 12, device=device)

    @staticmethod
    def command(base_velocity: torch.Tensor, arm: torch.Tensor, torso_height: float = TORSO_HEIGHT) -> torch.Tensor:
        """(n, 25) command from (n, 3) [vx, vy, wz] and (n, 7) arm targets; legs not overridden."""
        command = torch.zeros(base_velocity.shape[0], COMMAND_SIZE, device=base_velocity.device)
        command[:, COMMAND_BASE] = base_velocity
        command[:, COMMAND_ARM] = arm
        command[:, COMMAND_TORSO.stop - 1] = torso_height
        return command

    def observation(self, qpos: torch.Tensor, qvel: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        qpos = qpos.float()
        qvel = qvel.float()
        quat = qpos[:, self.base_qpos + 3 : self.base_qpos + 7]
        linear = rotate_inverse(quat, qvel[:, self.base_qvel : self.base_qvel + 3])
        angular = qvel[:, self.base_qvel + 3 : self.base_qvel + 6]
        gravity = rotate_inverse(quat, self.gravity.expand_as(linear))
        joints = qpos[:, self.joint_qpos : self.joint_qpos + 19] - self.default_joints
        velocities = qvel[:, self.joint_qvel : self.joint_qvel + 19]
        return torch.cat(
            [
                linear, angular, gravity, command.float(),
                joints[:, self.policy_order], velocities[:, self.policy_order], self.last_action,
            ],
            dim=1,
        )  # fmt: skip

    def targets(self, action: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        """(n, 19) actuator targets from the raw (n, 12) network output."""
        legs = self.default_joints[:12] + ACTION_SCALE * action[:, self.leg_order]
        overrides = command[:, COMMAND_LEGS].float()
        overridden = overrides.reshape(-1, 4, 3).norm(dim=-1) > 0  # per leg
        # judo overrides at most the first leg with a nonzero command
        first = overridden & (torch.cumsum(overridden.int(), dim=1) == 1)
        legs = torch.where(first.repeat_interleave(3, dim=1), overrides, legs)
        return torch.cat([legs, command[:, COMMAND_ARM].float()], dim=1)

    @torch.no_grad()
    def forward(self, qpos: torch.Tensor, qvel: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        """One 50 Hz policy step: targets to hold for PHYSICS_SUBSTEPS; updates last_action."""
        action = self.network(self.observation(qpos, qvel, command))
        self.last_action.copy_(action)
        return self.targets(action, command)

    def reset(self, worlds: torch.Tensor | None = None) -> None:
        if worlds is None:
            self.last_action = torch.zeros_like(self.last_action)
        else:
            self.last_action[worlds] = 0.0
