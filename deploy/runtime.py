"""The deployment runtime: a fixed-rate loop from measured state to joint targets.

Every 1/50 s: read the latest state from a `StateSource` (motion capture plus the
robot's own sensing on hardware), build the actor observation with the task's own code
on a one-world "shadow" model holding the measured state, run the exported policy, let
the frozen low-level controller turn the delta action into joint targets, and send them
to a `RobotInterface`. A Spot or G1 bridge implements those two small interfaces; the
loop does not change.

Safety: a state older than `max_state_age_s`, a non-finite state or a non-finite policy
output stops the loop and sends `hold()` (zero velocity command, hold pose). A cycle
that takes longer than its period is an overrun: counted and reported, not hidden.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import torch

from tasks.env import Env
from tasks.robots.base import CONTROL_DT


@dataclass(frozen=True)
class StateSample:
    stamp_s: float  # when the state was measured (the source's clock = the loop's clock)
    qpos: np.ndarray
    qvel: np.ndarray
    goal: np.ndarray


class StateSource(Protocol):
    def read(self) -> StateSample | None: ...


class RobotInterface(Protocol):
    def send(self, targets: np.ndarray) -> None: ...

    def hold(self) -> None: ...


@dataclass
class RuntimeReport:
    cycles: int = 0
    overruns: int = 0
    worst_cycle_s: float = 0.0
    stopped: str | None = None  # why the loop stopped the robot, if it did
    events: list[str] = field(default_factory=list)


class Runtime:
    def __init__(
        self,
        shadow: Env,
        policy: torch.nn.Module,
        robot: RobotInterface,
        source: StateSource,
        clock=time.monotonic,
        max_state_age_s: float = 0.1,
    ) -> None:
        if shadow.nworld != 1:
            raise ValueError(f"the shadow model must have 1 world, not {shadow.nworld}")
        self.shadow = shadow
        self.policy = policy.eval()
        self.robot = robot
        self.source = source
        self.clock = clock
        self.max_state_age_s = max_state_age_s

    def _stop(self, report: RuntimeReport, reason: str) -> RuntimeReport:
        self.robot.hold()
        report.stopped = reason
        report.events.append(f"cycle {report.cycles}: {reason}; robot told to hold")
        return report

    @torch.no_grad()
    def cycle(self, report: RuntimeReport) -> bool:
        """One control cycle; False once the robot has been stopped."""
        sample = self.source.read()
        now = self.clock()
        if sample is None or now - sample.stamp_s > self.max_state_age_s:
            self._stop(report, "stale state")
            return False
        if not (np.isfinite(sample.qpos).all() and np.isfinite(sample.qvel).all()):
            self._stop(report, "non-finite state")
            return False
        sim = self.shadow.sim
        sim.qpos[0] = torch.as_tensor(sample.qpos, dtype=sim.dtype)
        sim.qvel[0] = torch.as_tensor(sample.qvel, dtype=sim.dtype)
        self.shadow.goal[0] = torch.as_tensor(sample.goal, dtype=torch.float32)
        sim.forward()
        actor_obs, _ = self.shadow.task.observe(self.shadow)
        action = self.policy(actor_obs)
        if not bool(torch.isfinite(action).all()):
            self._stop(report, "non-finite policy output")
            return False
        targets = self.shadow.controller.act(sim.qpos, sim.qvel, action)
        self.robot.send(targets[0].double().cpu().numpy())
        return True

    def run(self, cycles: int, sleep: bool = True) -> RuntimeReport:
        report = RuntimeReport()
        deadline = self.clock()
        for _ in range(cycles):
            started = self.clock()
            if not self.cycle(report):
                return report
            report.cycles += 1
            spent = self.clock() - started
            report.worst_cycle_s = max(report.worst_cycle_s, spent)
            if spent > CONTROL_DT:
                report.overruns += 1
                late_ms = 1000 * (spent - CONTROL_DT)
                report.events.append(
                    f"cycle {report.cycles}: overran its {1000 * CONTROL_DT:.0f} ms by {late_ms:.1f} ms"
                )
            deadline += CONTROL_DT
            if sleep:
                time.sleep(max(0.0, deadline - self.clock()))
        return report


class SimulatedRobot:
    """A `RobotInterface` and `StateSource` over a one-world plant simulation."""

    def __init__(self, plant: Env, clock=time.monotonic) -> None:
        self.plant = plant
        self.clock = clock
        self.held = False

    def read(self) -> StateSample:
        sim = self.plant.sim
        return StateSample(
            stamp_s=self.clock(),
            qpos=sim.qpos[0].double().cpu().numpy().copy(),
            qvel=sim.qvel[0].double().cpu().numpy().copy(),
            goal=self.plant.goal[0].cpu().numpy().copy(),
        )

    def send(self, targets: np.ndarray) -> None:
        sim = self.plant.sim
        sim.ctrl[0] = torch.as_tensor(targets, dtype=sim.dtype)
        sim.step(self.plant.physics_substeps)

    def hold(self) -> None:
        """Zero the commanded base velocity; joint targets stay where they were."""
        self.held = True
        base = self.plant.task.robot.limits.base_size
        self.plant.controller.command[:, :base] = 0.0
