"""What a task is: one place that defines a loco-manipulation problem.

A task names its robot, builds its scene, samples initial states and goals, says when
an episode succeeds, crashes or times out, gives the paper's sparse reward, builds the
actor's (noisy) and the critic's (exact) observations, randomises the object, and labels
which robot part group touches the object at each step (the contact mode). Everything
here is batched over worlds and reads MuJoCo sensors, so it runs unchanged on both
backends. Dense SMPC costs are not here: they live in `costs/<task>.py`.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from enum import IntEnum
from typing import TYPE_CHECKING, ClassVar

import mujoco
import torch
from pydantic import Field, model_validator

from tasks.geometry import z_axis_up
from tasks.robots.base import CONTROL_DT, Robot
from tasks.strict import StrictModel

if TYPE_CHECKING:
    from tasks.env import Env


class ContactMode(IntEnum):
    """Which robot part group touches the object at a step."""

    NONE = 0
    ARM = 1
    LEGS = 2
    BODY = 3
    MIXED = 4


MAX_SCALE = 10.0  # largest randomisation factor of an object parameter

GROUP_MODES = {"arm": ContactMode.ARM, "legs": ContactMode.LEGS, "body": ContactMode.BODY}


class Range(StrictModel):
    """A closed interval [low, high] for uniform sampling."""

    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if self.low > self.high:
            raise ValueError(f"low={self.low} must be <= high={self.high}")
        return self

    def sample(self, n: int, generator: torch.Generator) -> torch.Tensor:
        return self.low + (self.high - self.low) * torch.rand(n, generator=generator, dtype=torch.float64)


class CrashLimits(StrictModel):
    min_base_height_m: float = Field(ge=0, description="the torso's site below this height is a crash")
    max_tilt_rad: float = Field(gt=0, le=math.pi, description="the torso tilted more than this is a crash")


class Randomization(StrictModel):
    """Scale factors of the object's nominal parameters, drawn per episode."""

    mass_scale: Range = Range(low=0.8, high=1.2)
    size_scale: Range = Range(low=0.9, high=1.1)
    friction_scale: Range = Range(low=0.7, high=1.3)

    @model_validator(mode="after")
    def _positive(self) -> Randomization:
        """Beyond these factors the scene is another scene, and its physics may go unstable."""
        for name in ("mass_scale", "size_scale", "friction_scale"):
            scale = getattr(self, name)
            if scale.low <= 0:
                raise ValueError(f"{name}.low must be > 0")
            if scale.high > MAX_SCALE:
                raise ValueError(f"{name}.high={scale.high} must be <= {MAX_SCALE}")
        return self


MAX_LATENCY_CYCLES = 4  # as many as `deploy sim2sim` can add


class DeploymentRandomization(StrictModel):
    """What a real robot does to the policy's observations, drawn per episode so that the
    policy meets it in training (`deploy sim2sim` adds the same at run time: a policy
    trained without it falls in a fifth of its reach episodes at three cycles of latency).
    Off by default, as in the paper; the actor's observations only, never the critic's or
    the planner's. An expert dataset holds the teacher's observations as its sample worlds
    recorded them, without latency: mixed in, they teach the mapping the deployed policy
    starts from, and the online transitions the delayed one."""

    max_latency_cycles: int = Field(
        default=0,
        ge=0,
        le=MAX_LATENCY_CYCLES,
        description="the actor sees the observation of 0..N control cycles ago, N drawn per episode",
    )
    noise_scale: Range = Field(
        default=Range(low=1.0, high=1.0),
        description="the actor's observation noise std (observation_noise) times a factor drawn per episode",
    )

    @model_validator(mode="after")
    def _bounded(self) -> DeploymentRandomization:
        if self.noise_scale.low < 0:
            raise ValueError("noise_scale.low must be >= 0")
        if self.noise_scale.high > MAX_SCALE:
            raise ValueError(f"noise_scale.high={self.noise_scale.high} must be <= {MAX_SCALE}")
        return self

    @property
    def active(self) -> bool:
        return self.max_latency_cycles > 0 or self.noise_scale.low != self.noise_scale.high or self.noise_scale.low != 1


class TaskConfig(StrictModel):
    time_limit_s: float = Field(gt=0, le=600, description="episode length before truncation")
    gamma: float = Field(default=0.99, gt=0, lt=1, description="discount; sets the crash penalty")
    observation_noise: float = Field(default=0.01, ge=0, le=1, description="std of the actor's observation noise")
    crash: CrashLimits
    randomization: Randomization = Randomization()
    deployment: DeploymentRandomization = DeploymentRandomization()
    actor_view_fields: ClassVar[frozenset[str]] = frozenset()
    """Fields that change only what the actor observes: the episodes, and an SMPC run on
    them, are the same whatever their values, so a teacher's stored result stands for
    policies that differ in them (`workbench.planning.same_episodes`)."""

    @property
    def max_steps(self) -> int:
        return round(self.time_limit_s / CONTROL_DT)


class Task(ABC):
    """A loco-manipulation problem; subclasses fill in the abstract parts."""

    name: ClassVar[str]
    """The task's name everywhere (presets, CLI, datasets): its module's name, `tasks/<name>.py`."""
    listing_rank: ClassVar[int] = 100
    """Where the task comes in listings (CLI choices, errors, test ids): lower first, ties by
    name. The shipped tasks list the toy first, then Spot's, then G1's; a new task may leave
    this and follows them."""
    config_type: ClassVar[type[TaskConfig]]
    robot_type: ClassVar[type[Robot]]
    object_body: ClassVar[str | None] = None
    """The manipulated body, if any: contact modes and randomisation refer to it."""
    intended_mode: ClassVar[ContactMode | None] = None
    """The one contact mode the task should be solved in (the paper's single-mode data):
    weight search scores the share of contact steps in it; None for a task without an object."""
    training_overrides: ClassVar[dict[str, object]] = {}
    """TD3 settings this task trains with instead of the defaults (field names of
    `rl.config.TD3Config`), where the paper tuned them per robot; a preset's own training
    settings still win."""

    def __init__(self, config: TaskConfig | None = None) -> None:
        self.config = config if config is not None else self.config_type()
        self.robot = self.robot_type()

    # --- scene --------------------------------------------------------------------------
    @abstractmethod
    def add_objects(self, spec: mujoco.MjSpec) -> None:
        """Add the task's objects (and their sensors) to the robot's spec."""

    def build_model(self) -> mujoco.MjModel:
        spec = self.robot.spec()
        self.add_objects(spec)
        if self.object_body is not None:
            self._add_contact_sensors(spec)
        qpos, ctrl = self.robot.home(spec.compile())
        spec.add_key(name="home", qpos=qpos.tolist(), ctrl=ctrl.tolist())
        return spec.compile()

    @functools.cached_property
    def contact_sensors(self) -> tuple[tuple[str, ...], ...]:
        """Per part group (in `robot.part_groups`' order), the names of its contact sensors
        with the object: one per member body or subtree."""
        return tuple(
            tuple(f"contact_{group}_{i}" for i in range(len(members)))
            for group, members in self.robot.part_groups.items()
        )

    def _add_contact_sensors(self, spec: mujoco.MjSpec) -> None:
        for names, members in zip(self.contact_sensors, self.robot.part_groups.values(), strict=True):
            for name, member in zip(names, members, strict=True):
                sensor = spec.add_sensor(
                    name=name,
                    type=mujoco.mjtSensor.mjSENS_CONTACT,
                    objtype=mujoco.mjtObj.mjOBJ_XBODY if member.startswith("subtree:") else mujoco.mjtObj.mjOBJ_BODY,
                    objname=member.removeprefix("subtree:"),
                    reftype=mujoco.mjtObj.mjOBJ_BODY,
                    refname=self.object_body,
                )
                sensor.intprm[0] = 1  # data: found
                sensor.intprm[2] = 1  # num: one slot, whose value is the number of matches

    # --- episodes -----------------------------------------------------------------------
    @abstractmethod
    def sample_episode(self, env: Env, worlds: torch.Tensor) -> None:
        """Write initial qpos of `worlds` into env.sim and their goals into env.goal."""

    @abstractmethod
    def success(self, env: Env) -> torch.Tensor:
        """(nworld,) bool: the goal is reached."""

    def crashed(self, env: Env) -> torch.Tensor:
        """(nworld,) bool: the torso fell below its height limit or tilted past its limit."""
        height = env.sensor("base_pos")[:, 2]
        up_z = z_axis_up(env.sensor("base_quat"))
        limits = self.config.crash
        return (height < limits.min_base_height_m) | (up_z < math.cos(limits.max_tilt_rad))

    def sparse_reward(self, success: torch.Tensor, crashed: torch.Tensor) -> torch.Tensor:
        """The paper's reward: 0 at goal, -1 otherwise, -2/(1-gamma) on a crash."""
        reward = torch.where(success, 0.0, -1.0)
        return torch.where(crashed, -2.0 / (1.0 - self.config.gamma), reward)

    @abstractmethod
    def observe(self, env: Env) -> tuple[torch.Tensor, torch.Tensor]:
        """(actor observation without noise, critic observation), each (nworld, dim)."""

    def touching(self, env: Env) -> torch.Tensor:
        """(nworld, part groups) bool: which of the robot's part groups touch the object, in
        the order of `robot.part_groups` (all False for a task without an object)."""
        groups = self.robot.part_groups
        if self.object_body is None:
            return torch.zeros(env.nworld, len(groups), dtype=torch.bool, device=env.device)
        return env.sensor_sums(self.contact_sensors) > 0

    def contact_mode(self, env: Env) -> torch.Tensor:
        """(nworld,) ContactMode of the current step."""
        if self.object_body is None:
            return torch.zeros(env.nworld, dtype=torch.long, device=env.device)
        touching = self.touching(env)
        count = touching.sum(dim=1)
        first = touching.int().argmax(dim=1)
        single = torch.zeros_like(count)
        for index, group in enumerate(self.robot.part_groups):  # no lookup table: no host copy
            single = torch.where(first == index, int(GROUP_MODES[group]), single)
        mode = torch.where(count == 1, single, torch.full_like(single, ContactMode.MIXED))
        return torch.where(count == 0, torch.zeros_like(mode), mode)
