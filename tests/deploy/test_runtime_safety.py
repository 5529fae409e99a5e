"""The runtime holds the robot on any input it cannot trust, and on any failure inside a
cycle; an exported policy's actions stay inside [-1, 1] exactly, and its metadata holds
everything needed to run it and nothing of the machine that exported it."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import onnxruntime
import pytest
import torch

from deploy.export import export_policy
from deploy.runtime import Runtime, SimulatedRobot, StateSample
from rl.config import TD3Config
from rl.networks import Actor
from rl.trainer import Trainer
from tasks.env import Env
from tasks.registry import make_task


def _setup() -> tuple[Runtime, SimulatedRobot]:
    task = make_task("toy_push")
    plant = Env(task, "mujoco", nworld=1, seed=0)
    shadow = Env(task, "mujoco", nworld=1, seed=1, model=plant.model)
    robot = SimulatedRobot(plant)
    return Runtime(shadow, Actor(shadow.observe()[0].shape[1], 2, (32,)), robot, robot), robot


class _Tampered:
    """A source whose third reading is changed by `tamper` (the first two are good)."""

    def __init__(self, robot: SimulatedRobot, tamper: Callable[[StateSample], StateSample]) -> None:
        self.robot, self.tamper, self.reads = robot, tamper, 0

    def read(self) -> StateSample:
        self.reads += 1
        sample = self.robot.read()
        return sample if self.reads < 3 else self.tamper(sample)


def _with(sample: StateSample, **changes: np.ndarray | float) -> StateSample:
    return StateSample(**{**sample.__dict__, **changes})


def _raise(sample: StateSample) -> StateSample:
    raise ConnectionError("motion capture dropped out")


TAMPERS = {
    "infinite goal": (lambda s: _with(s, goal=np.full_like(s.goal, np.inf)), "non-finite goal"),
    "huge qpos": (lambda s: _with(s, qpos=np.full_like(s.qpos, 1e30)), "qpos out of range"),
    "huge qvel": (lambda s: _with(s, qvel=np.full_like(s.qvel, 1e6)), "qvel out of range"),
    "qpos one short": (lambda s: _with(s, qpos=s.qpos[:-1]), "malformed state: qpos"),
    "goal one short": (lambda s: _with(s, goal=s.goal[:-1]), "malformed state: goal"),
    "source raises": (_raise, "exception in cycle: ConnectionError"),
    "NaN stamp": (lambda s: _with(s, stamp_s=float("nan")), "stale state: stamp nan is not finite"),
    "stamp from the future": (lambda s: _with(s, stamp_s=s.stamp_s + 1.0), "stale state: stamped 1.000 s ahead"),
}


@pytest.mark.parametrize("case", list(TAMPERS))
def test_untrusted_input_holds_the_robot(case: str) -> None:
    runtime, robot = _setup()
    tamper, reason = TAMPERS[case]
    runtime.source = _Tampered(robot, tamper)
    report = runtime.run(10, sleep=False)
    assert report.stopped is not None and report.stopped.startswith(reason), report.stopped
    assert report.cycles == 2 and robot.held
    assert float(robot.plant.controller.command[0].abs().max()) == 0.0


def test_an_exception_while_sending_holds_the_robot() -> None:
    runtime, robot = _setup()

    def broken(targets: np.ndarray) -> None:
        raise OSError("bus off")

    robot.send = broken
    report = runtime.run(5, sleep=False)
    assert report.stopped == "exception in cycle: OSError: bus off" and robot.held and report.cycles == 0


def test_a_failing_hold_is_reported_with_the_reason_the_robot_was_stopped() -> None:
    runtime, robot = _setup()
    runtime.source = _Tampered(robot, lambda s: _with(s, qpos=np.full_like(s.qpos, np.nan)))

    def broken() -> None:
        raise OSError("bus off")

    robot.hold = broken
    report = runtime.run(10, sleep=False)
    assert report.stopped == "non-finite state; hold failed: OSError: bus off"
    assert report.hold_failed and report.cycles == 2
    assert report.events == ["cycle 2: non-finite state; hold failed: OSError: bus off"]


class _Overshooting(torch.nn.Module):
    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.full((observation.shape[0], 2), 1.5)


def test_a_policy_output_past_its_range_holds_the_robot() -> None:
    runtime, robot = _setup()
    runtime.policy = _Overshooting()
    report = runtime.run(5, sleep=False)
    assert report.stopped == "policy output out of range [-1, 1]" and robot.held


TINY = {"num_envs": 4, "batch_size": 32, "buffer_size": 1000, "actor_hidden": (64, 64), "critic_hidden": (32,),
        "eval_interval": 5, "eval_episodes": 2, "learning_starts": 2, "checkpoint_interval": 5}  # fmt: skip


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    trainer = Trainer(make_task("toy_push"), TD3Config(**TINY), out, device="cpu")
    trainer.train(10, progress=False)
    with torch.no_grad():  # a last layer that saturates tanh, where float32 rounding shows
        trainer.agent.actor.net[-1].weight.mul_(200.0)
    trainer.save(out / "checkpoint.pt")
    return export_policy(out / "checkpoint.pt", "onnx")


def test_exported_actions_never_leave_the_unit_interval(exported: Path) -> None:
    session = onnxruntime.InferenceSession(str(exported))
    size = session.get_inputs()[0].shape[1]
    observations = np.random.default_rng(0).normal(scale=5.0, size=(200_000, size)).astype(np.float32)
    actions = session.run(None, {"actor_obs": observations})[0]
    assert np.abs(actions).max() <= 1.0


def test_policy_metadata_has_the_normaliser_and_no_local_paths(exported: Path) -> None:
    text = exported.with_name(exported.name + ".json").read_text()
    metadata = json.loads(text)
    assert metadata["observation"]["normalizer_clip"] == 10.0
    assert metadata["observation"]["normalizer_epsilon"] == 1e-8
    assert metadata["training_run"] == "."  # the run folder, relative to the policy file
    assert str(exported.parent) not in text and '"/' not in text
