"""The deployment loop: it drives a simulated robot, and it stops the robot safely on a
stale or non-finite state or a non-finite policy output; overruns are counted."""

from __future__ import annotations

import time

import numpy as np
import torch

from deploy.runtime import Runtime, RuntimeReport, SimulatedRobot, StateSample
from rl.networks import Actor
from tasks.env import Env
from tasks.registry import make_task


def _setup(policy: torch.nn.Module | None = None) -> tuple[Runtime, SimulatedRobot, Env]:
    task = make_task("toy_push")
    plant = Env(task, "mujoco", nworld=1, seed=0)
    shadow = Env(task, "mujoco", nworld=1, seed=1, model=plant.model)
    size = shadow.observe()[0].shape[1]
    robot = SimulatedRobot(plant)
    runtime = Runtime(shadow, policy or Actor(size, 2, (32,)), robot, robot)
    return runtime, robot, plant


def test_runtime_drives_the_simulated_robot() -> None:
    runtime, robot, plant = _setup()
    start = plant.sim.qpos[0, :2].clone()
    report = runtime.run(25, sleep=False)
    assert report.cycles == 25 and report.stopped is None and not robot.held
    assert float(plant.sim.time[0]) > 0.49  # 25 cycles x 2 substeps x 0.01 s
    assert float((plant.sim.qpos[0, :2] - start).norm()) > 0.0


class _Broken:
    def __init__(self, robot: SimulatedRobot, mode: str) -> None:
        self.robot, self.mode, self.reads = robot, mode, 0

    def read(self) -> StateSample | None:
        self.reads += 1
        sample = self.robot.read()
        if self.reads < 3:
            return sample
        if self.mode == "nan":
            sample.qpos[0] = np.nan
            return sample
        return StateSample(stamp_s=sample.stamp_s - 1.0, qpos=sample.qpos, qvel=sample.qvel, goal=sample.goal)


def test_non_finite_or_stale_state_stops_the_robot() -> None:
    for mode, reason in (("nan", "non-finite state"), ("stale", "stale state")):
        runtime, robot, _ = _setup()
        runtime.source = _Broken(robot, mode)
        report = runtime.run(10, sleep=False)
        assert report.stopped == reason and report.cycles == 2 and robot.held
        assert float(robot.plant.controller.command[0].abs().max()) == 0.0


class _NanPolicy(torch.nn.Module):
    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.full((observation.shape[0], 2), float("nan"))


class _SlowPolicy(torch.nn.Module):
    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        time.sleep(0.03)  # longer than the 20 ms period, on purpose
        return torch.zeros(observation.shape[0], 2)


def test_non_finite_policy_output_stops_the_robot() -> None:
    runtime, robot, _ = _setup(_NanPolicy())
    report = runtime.run(5, sleep=False)
    assert report.stopped == "non-finite policy output" and robot.held


def test_overruns_are_counted_and_reported() -> None:
    runtime, _, _ = _setup(_SlowPolicy())
    report = runtime.run(3, sleep=False)
    assert report.overruns == 3 and report.worst_cycle_s > 0.02
    assert "overran its 20 ms" in report.events[0]


class _Sent:
    """The simulated robot, keeping what it was sent."""

    def __init__(self, robot: SimulatedRobot) -> None:
        self.robot, self.targets = robot, []

    def send(self, targets: np.ndarray) -> None:
        self.targets.append(targets.copy())
        self.robot.send(targets)

    def hold(self) -> None:
        self.robot.hold()


def test_an_on_board_low_level_controller_acts_on_the_fresh_state_not_the_policys() -> None:
    """Spot's walking controller maps state to joint targets: given a fresh source, the
    targets follow the robot's state now, while the policy still sees its late sample."""
    task = make_task("spot_reach", {"observation_noise": 0.0})
    plant = Env(task, "mujoco", nworld=1, seed=0)
    robot = SimulatedRobot(plant)
    late = robot.read()
    for _ in range(10):
        plant.step(torch.full((1, plant.action_size), 0.5))
    fresh = robot.read()

    class Late:
        def read(self) -> StateSample:
            return StateSample(stamp_s=robot.read().stamp_s, qpos=late.qpos, qvel=late.qvel, goal=late.goal)

    class Still(torch.nn.Module):
        def forward(self, observation: torch.Tensor) -> torch.Tensor:
            return torch.zeros(observation.shape[0], plant.action_size)

    def first_targets(low_level_source: SimulatedRobot | None) -> np.ndarray:
        shadow = Env(task, "mujoco", nworld=1, seed=1, model=plant.model)
        sent = _Sent(robot)
        runtime = Runtime(shadow, Still(), sent, Late(), low_level_source=low_level_source)
        report = RuntimeReport()
        assert runtime.cycle(report), report.stopped
        return sent.targets[0]

    def targets_from(sample: StateSample) -> np.ndarray:
        shadow = Env(task, "mujoco", nworld=1, seed=1, model=plant.model)
        qpos = torch.as_tensor(sample.qpos, dtype=shadow.sim.dtype)[None]
        qvel = torch.as_tensor(sample.qvel, dtype=shadow.sim.dtype)[None]
        return shadow.controller.act(qpos, qvel, torch.zeros(1, plant.action_size))[0].double().numpy()

    on_board = first_targets(robot)
    off_board = first_targets(None)
    assert np.allclose(on_board, targets_from(fresh)) and np.allclose(off_board, targets_from(late))
    assert not np.allclose(on_board, off_board)
