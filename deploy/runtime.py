"""The deployment runtime: a fixed-rate loop from measured state to joint targets.

Every 1/50 s: read the latest state from a `StateSource` (motion capture plus the
robot's own sensing on hardware), build the actor observation with the task's own code
on a one-world "shadow" model holding the measured state, run the exported policy, let
the frozen low-level controller turn the delta action into joint targets, and send them
to a `RobotInterface`. A Spot or G1 bridge implements those two small interfaces; the
loop does not change.

Safety: the loop stops and sends `hold()` (zero velocity command, hold pose) on a state
older than `max_state_age_s`, or whose stamp is not finite or lies ahead of the loop's
clock by more than `CLOCK_SKEW_TOLERANCE_S` (its age is then unknown); on a state or
goal of the wrong size, non-finite, larger than `max_abs_state` or past a joint's
limits by more than `JOINT_LIMIT_MARGIN`; on a non-finite policy output or one outside
[-1, 1]; and on any exception inside a cycle. It never sends a command computed from
input it did not check. The reason is recorded before `hold()` is sent, so a `hold()`
that raises still leaves it in the report, marked as a failed hold (the robot may still
be moving: the bridge's own e-stop is next). A cycle that takes longer than its period
is an overrun: counted and reported, not hidden.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import torch

from tasks.env import Env
from tasks.robots.base import CONTROL_DT

# How far (m or rad) a measured joint may read past its model limit: sensor noise and
# contact penetration, not a joint that has left its range.
JOINT_LIMIT_MARGIN = 0.1
# Exported actions are clamped to [-1, 1]; anything further out is a wrong policy.
ACTION_TOLERANCE = 1e-3
# How far (s) a state's stamp may lie ahead of the loop's clock: sources stamp on clocks
# synchronised to it (PTP keeps them within microseconds, NTP within a few milliseconds).
# A stamp further ahead is a broken clock or a corrupt sample, and its age is unknown.
CLOCK_SKEW_TOLERANCE_S = 0.01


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
    hold_failed: bool = False  # `hold()` itself raised: the robot may not be holding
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
        max_abs_state: float = 1e3,
        low_level_source: StateSource | None = None,
    ) -> None:
        """`max_abs_state` bounds every qpos, qvel and goal entry (m, rad, m/s, rad/s): no
        robot of these tasks is a kilometre away or turning a thousand radians a second.
        `low_level_source`: the state the frozen low-level controller acts on, where it is
        not the policy's (a walking controller on board reads the robot's own fresh state,
        while the policy's arrives late); None: the same sample."""
        if shadow.nworld != 1:
            raise ValueError(f"the shadow model must have 1 world, not {shadow.nworld}")
        self.shadow = shadow
        self.policy = policy.eval()
        self.robot = robot
        self.source = source
        self.low_level_source = low_level_source
        self.clock = clock
        self.max_state_age_s = max_state_age_s
        self.max_abs_state = max_abs_state
        model = shadow.model
        limited = np.flatnonzero(model.jnt_limited.astype(bool) & (model.jnt_type >= 2))  # slide and hinge
        self._limited_qpos = model.jnt_qposadr[limited]
        self._joint_range = model.jnt_range[limited]
        self._sizes = {"qpos": model.nq, "qvel": model.nv, "goal": shadow.goal.shape[1]}

    def _stop(self, report: RuntimeReport, reason: str) -> RuntimeReport:
        """Record why, then hold. Never raises: a bridge whose `hold()` fails is reported
        as such, not as a traceback that loses the reason the robot was stopped."""
        report.stopped = reason
        try:
            self.robot.hold()
        except Exception as error:  # the report must survive a broken bridge
            report.hold_failed = True
            report.stopped = f"{reason}; hold failed: {type(error).__name__}: {error}"
            report.events.append(f"cycle {report.cycles}: {report.stopped}")
            return report
        report.events.append(f"cycle {report.cycles}: {reason}; robot told to hold")
        return report

    def stamp_problem(self, stamp_s: float, now: float) -> str | None:
        """Why a state stamped `stamp_s` is stale at `now`, or None if it is fresh. A stamp
        that is NaN or ahead of the clock would pass an age test (`now - stamp` is NaN or
        negative), so both are refused first."""
        if not math.isfinite(stamp_s):
            return f"stale state: stamp {stamp_s} is not finite"
        if stamp_s - now > CLOCK_SKEW_TOLERANCE_S:
            return (
                f"stale state: stamped {stamp_s - now:.3f} s ahead of the clock (tolerance {CLOCK_SKEW_TOLERANCE_S} s)"
            )
        if now - stamp_s > self.max_state_age_s:
            return "stale state"
        return None

    def check(self, sample: StateSample) -> str | None:
        """Why `sample` must not be acted on, or None if it may."""
        arrays = {name: np.asarray(getattr(sample, name), dtype=np.float64) for name in self._sizes}
        for name, size in self._sizes.items():
            if arrays[name].shape != (size,):
                return f"malformed state: {name} has shape {arrays[name].shape}, not ({size},)"
        for name, values in arrays.items():
            if not np.isfinite(values).all():
                return f"non-finite {'goal' if name == 'goal' else 'state'}"
            if np.abs(values).max(initial=0.0) > self.max_abs_state:
                return f"{name} out of range: |{name}| > {self.max_abs_state:g}"
        joints = arrays["qpos"][self._limited_qpos]
        low, high = self._joint_range[:, 0] - JOINT_LIMIT_MARGIN, self._joint_range[:, 1] + JOINT_LIMIT_MARGIN
        if ((joints < low) | (joints > high)).any():
            return "qpos out of range: a joint is past its limits"
        return None

    @torch.no_grad()
    def cycle(self, report: RuntimeReport) -> bool:
        """One control cycle; False once the robot has been stopped. Whatever goes wrong
        inside it, a bridge's own exception included, ends in `hold()`."""
        try:
            return self._cycle(report)
        except Exception as error:  # any failure must stop the robot
            self._stop(report, f"exception in cycle: {type(error).__name__}: {error}")
            return False

    def _cycle(self, report: RuntimeReport) -> bool:
        sample = self.source.read()
        now = self.clock()
        problem = "stale state" if sample is None else self.stamp_problem(float(sample.stamp_s), now)
        if problem is None:
            problem = self.check(sample)
        if problem is not None:
            self._stop(report, problem)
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
        if float(action.abs().max()) > 1.0 + ACTION_TOLERANCE:
            self._stop(report, "policy output out of range [-1, 1]")
            return False
        if self.low_level_source is not None:
            fresh = self.low_level_source.read()
            if fresh is None:
                self._stop(report, "no state for the low-level controller")
                return False
            sim.qpos[0] = torch.as_tensor(fresh.qpos, dtype=sim.dtype)
            sim.qvel[0] = torch.as_tensor(fresh.qvel, dtype=sim.dtype)
        targets = self.shadow.controller.act(sim.qpos, sim.qvel, action.clamp(-1.0, 1.0))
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
