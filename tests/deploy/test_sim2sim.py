"""The sim-to-sim harness: what it injects between plant and policy."""

from __future__ import annotations

import numpy as np
import pytest

from deploy.runtime import SimulatedRobot
from deploy.sim2sim import Disturbances, DisturbedSource
from tasks.env import Env
from tasks.registry import make_task


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_the_policy_sees_states_latency_cycles_old_with_noise() -> None:
    plant = Env(make_task("toy_push"), "mujoco", nworld=1, seed=0)
    clock = _Clock()
    robot = SimulatedRobot(plant, clock=clock)
    source = DisturbedSource(robot, Disturbances(position_noise_m=0.01, velocity_noise=0.0, latency_cycles=2), seed=0)
    seen = []
    for cycle in range(4):
        seen.append(source.read().stamp_s)
        clock.now += 0.02
        plant.sim.qpos[0, 0] += 0.1 * (cycle + 1)
    assert seen == [0.0, 0.0, 0.0, pytest.approx(0.02)]  # two cycles late once the queue is full
    true = robot.read().qpos
    noisy = source.read().qpos
    assert not np.allclose(true, noisy)


def test_out_of_range_disturbances_name_the_field() -> None:
    with pytest.raises(ValueError, match="latency_cycles"):
        Disturbances(latency_cycles=9)
    with pytest.raises(ValueError, match="velocity_noise"):
        Disturbances(velocity_noise=-1.0)
