"""The high-level action the planner and the learner command, and the robot seam behind it.

The paper's high-level action is a *delta* of the current command (Section 3.2):
a in [-1, 1]^d moves the commanded base velocity [vx, vy, wz] and the arm joint
targets by at most `max_rate * dt` per 50 Hz step, and the command is clipped to its
bounds. So the maximum accelerations and speeds are enforced by the parametrisation
itself, for SMPC samples and RL actions alike. A `Robot` pairs a model with its frozen
low-level controller; its `Controller` keeps the command and the policy's recurrent
state per world, which tiling must copy along with the physics state.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import mujoco
import torch
from pydantic import BaseModel, ConfigDict, Field, model_validator
from torch import nn

CONTROL_RATE_HZ = 50
CONTROL_DT = 1.0 / CONTROL_RATE_HZ


class CommandLimits(BaseModel):
    """Bounds of the high-level command and how fast the delta action may move it."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    max_base_velocity: tuple[float, ...] = Field(description="|vx|, |vy| (m/s)[, |wz| (rad/s)]")
    max_base_acceleration: tuple[float, ...] = Field(description="m/s^2, m/s^2[, rad/s^2]")
    arm_lower: tuple[float, ...] = Field(description="lowest arm joint targets (rad)")
    arm_upper: tuple[float, ...] = Field(description="highest arm joint targets (rad)")
    max_arm_velocity: float = Field(gt=0, description="fastest change of an arm target (rad/s)")

    @model_validator(mode="after")
    def _consistent(self) -> CommandLimits:
        if len(self.max_base_velocity) != len(self.max_base_acceleration):
            raise ValueError("max_base_velocity and max_base_acceleration must have the same length")
        if len(self.arm_lower) != len(self.arm_upper):
            raise ValueError("arm_lower and arm_upper must have the same length")
        if any(lo > hi for lo, hi in zip(self.arm_lower, self.arm_upper, strict=True)):
            raise ValueError("arm_lower must be <= arm_upper joint by joint")
        if min(self.max_base_velocity) < 0 or min(self.max_base_acceleration) <= 0:
            raise ValueError("base velocity bounds must be >= 0 and accelerations > 0")
        return self

    @property
    def arm_size(self) -> int:
        return len(self.arm_lower)

    @property
    def base_size(self) -> int:
        return len(self.max_base_velocity)

    @property
    def size(self) -> int:
        return self.base_size + self.arm_size


class DeltaCommand(nn.Module):
    """command' = clip(command + action * rate * dt, lower, upper), batched."""

    def __init__(self, limits: CommandLimits, device: torch.device) -> None:
        super().__init__()
        speed = torch.tensor(limits.max_base_velocity, device=device)
        arm_lower = torch.tensor(limits.arm_lower, device=device)
        arm_upper = torch.tensor(limits.arm_upper, device=device)
        self.register_buffer("lower", torch.cat([-speed, arm_lower]))
        self.register_buffer("upper", torch.cat([speed, arm_upper]))
        rate = torch.cat(
            [
                torch.tensor(limits.max_base_acceleration, device=device),
                torch.full((limits.arm_size,), limits.max_arm_velocity, device=device),
            ]
        )
        self.register_buffer("step", rate * CONTROL_DT)

    def forward(self, command: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        action = action.clamp(-1.0, 1.0)
        return torch.clamp(command + action * self.step, self.lower, self.upper)


class Controller(nn.Module, ABC):
    """Per-world command plus the frozen low-level policy that turns it into actuator targets."""

    def __init__(self, limits: CommandLimits, home_arm: torch.Tensor, nworld: int) -> None:
        super().__init__()
        self.delta = DeltaCommand(limits, home_arm.device)
        base = torch.zeros(limits.base_size, device=home_arm.device)
        self.register_buffer("home_command", torch.cat([base, home_arm.float()]))
        self.command = self.home_command.repeat(nworld, 1)

    @abstractmethod
    def targets(self, qpos: torch.Tensor, qvel: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        """Actuator targets (n, nu) for the command, from the frozen policy (one 50 Hz step)."""

    @abstractmethod
    def recurrent(self) -> list[torch.Tensor]:
        """The policy's per-world state tensors, (nworld, ...) each, besides the command."""

    @torch.no_grad()
    def act(self, qpos: torch.Tensor, qvel: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Apply a high-level action: move the command, then ask the policy for targets."""
        self.command.copy_(self.delta(self.command, action.to(self.command)))
        return self.targets(qpos, qvel, self.command)

    def reset(self, worlds: torch.Tensor) -> None:
        self.command[worlds] = self.home_command
        for tensor in self.recurrent():
            tensor[worlds] = self._initial(tensor)

    def _initial(self, tensor: torch.Tensor) -> torch.Tensor | float:
        return 0.0

    def get_state(self, worlds: torch.Tensor) -> torch.Tensor:
        parts = [self.command[worlds], *(t[worlds].reshape(worlds.numel(), -1).float() for t in self.recurrent())]
        return torch.cat(parts, dim=1)

    def set_state(self, state: torch.Tensor, worlds: torch.Tensor) -> None:
        start = self.command.shape[1]
        self.command[worlds] = state[:, :start]
        for tensor in self.recurrent():
            width = tensor[0].numel()
            tensor[worlds] = state[:, start : start + width].reshape(-1, *tensor.shape[1:]).to(tensor.dtype)
            start += width


class Robot(ABC):
    """A robot model with its frozen low-level controller and command limits."""

    name: str
    physics_substeps: int
    limits: CommandLimits
    base_body: str
    """The torso: crash limits and base observations refer to it."""
    base_joint: str
    """The base's joint: a free joint for the legged robots (tasks place the base through it)."""
    low_level_controller: str
    """Which frozen policy turns commands into joint targets (recorded with exported policies)."""
    part_groups: dict[str, tuple[str, ...]]
    """Contact-mode groups (arm, legs, body) -> (body names, 'subtree:' prefix for a subtree)."""
    hands: tuple[str, ...] = ()
    """The end effectors, as the names of their position sensors (`<hand>_pos`)."""
    arm_actuators: slice = slice(0, 0)
    """The actuators of the arm joints the command targets (not a gripper held closed)."""

    @abstractmethod
    def spec(self) -> mujoco.MjSpec:
        """The robot in an empty world with a floor, base sensors added."""

    @abstractmethod
    def home(self, spec: mujoco.MjSpec) -> tuple[list[float], list[float]]:
        """Home (qpos of the robot's joints incl. base, ctrl) for a compiled-later spec."""

    @abstractmethod
    def controller(self, model: mujoco.MjModel, nworld: int, device: torch.device) -> Controller:
        """A fresh controller for `nworld` worlds."""
