"""Sim-to-sim: the exported policy, through the deployment runtime, on another simulator.

`smpc2rl deploy sim2sim --policy P` loads the exported file (ONNX through onnxruntime,
or TorchScript) and its metadata, and runs whole episodes through `deploy.runtime` on
classic MuJoCo, the engine training does not use on a GPU. Between plant and policy
sit what a real robot adds: Gaussian noise on the measured positions and velocities, a
latency of whole control cycles (the state the policy sees is that many cycles old),
and the object randomisation of the task (mass, size, friction), drawn anew per episode.
Success and completion time are reported next to the training simulator's numbers from
the run's last evaluation.
"""

from __future__ import annotations

import json
from collections import deque
from pathlib import Path

import numpy as np
import torch
from pydantic import Field

from deploy.runtime import Runtime, RuntimeReport, SimulatedRobot, StateSample
from rl.completion import completion_times
from tasks.base import MAX_LATENCY_CYCLES
from tasks.env import Env
from tasks.files import read_document
from tasks.records import read_records
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from tasks.strict import StrictModel


class Disturbances(StrictModel):
    """What the second simulator does to the state the policy sees; the CLI's flags are
    generated from these fields, bounds and descriptions included."""

    position_noise_m: float = Field(
        default=0.005,
        ge=0,
        le=1,
        description="std of the noise on every measured qpos entry (quaternions are renormalised by MuJoCo)",
        json_schema_extra={"unit": "m, rad"},
    )
    velocity_noise: float = Field(default=0.05, ge=0, le=1, description="std of the noise on every measured qvel entry")
    latency_cycles: int = Field(
        default=1,
        ge=0,
        le=MAX_LATENCY_CYCLES,
        description="how many control cycles old the state the policy sees is (the runtime stops at 0.1 s)",
    )
    low_level_on_board: bool = Field(
        default=False,
        description="the frozen walking controller acts on the robot's fresh state, as one running on board "
        "does, so noise and latency reach the policy only (default: it acts on the policy's late, noisy state)",
    )


class ExportedPolicy(torch.nn.Module):
    """An exported actor as the runtime's policy: float32 observations in, actions out."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path = path
        if path.suffix == ".onnx":
            import onnxruntime

            self.session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
            self.module = None
        else:
            self.session = None
            self.module = torch.jit.load(str(path))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        if self.module is not None:
            return self.module(observation.float())
        (action,) = self.session.run(["action"], {"actor_obs": observation.float().cpu().numpy()})
        return torch.from_numpy(action)


class DisturbedSource:
    """The plant's state as the policy gets it: noisy, and `latency_cycles` old."""

    def __init__(self, robot: SimulatedRobot, disturbances: Disturbances, seed: int) -> None:
        self.robot = robot
        self.disturbances = disturbances
        self.random = np.random.default_rng(seed)
        self.queue: deque[StateSample] = deque(maxlen=disturbances.latency_cycles + 1)

    def read(self) -> StateSample:
        true = self.robot.read()
        d = self.disturbances
        noisy = StateSample(
            stamp_s=true.stamp_s,
            qpos=true.qpos + self.random.normal(0.0, d.position_noise_m, true.qpos.shape),
            qvel=true.qvel + self.random.normal(0.0, d.velocity_noise, true.qvel.shape),
            goal=true.goal,
        )
        self.queue.append(noisy)
        return self.queue[0]


def policy_metadata(policy: Path) -> dict:
    path = policy.with_name(policy.name + ".json")
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: export the policy with `smpc2rl export-policy`")
    return json.loads(read_document(path))


def sim2sim(policy: Path, episodes: int, disturbances: Disturbances, seed: int = 1000) -> dict:
    if episodes < 1:
        raise ValueError(f"episodes={episodes} must be >= 1")
    metadata = policy_metadata(policy)
    task = make_task(metadata["task"], metadata["task_config"])
    actor = ExportedPolicy(policy)
    plant = Env(task, "mujoco", nworld=1, seed=seed)
    shadow = Env(task, "mujoco", nworld=1, seed=seed + 1, model=plant.model)
    clock = _SimClock()
    successes, crashes, stops, times = 0, 0, 0, []
    for episode in range(episodes):
        plant.reset()
        shadow.controller.reset(torch.arange(1))
        robot = SimulatedRobot(plant, clock=clock)
        source = DisturbedSource(robot, disturbances, seed + episode)
        fresh = robot if disturbances.low_level_on_board else None
        runtime = Runtime(shadow, actor, robot, source, clock=clock, low_level_source=fresh)
        report = RuntimeReport()
        for step in range(1, task.config.max_steps + 1):
            if not runtime.cycle(report):
                stops += 1
                break
            clock.now += CONTROL_DT
            plant.sim.forward()
            if bool(task.success(plant)[0]):
                successes += 1
                times.append(step * CONTROL_DT)
                break
            if bool(task.crashed(plant)[0]):
                crashes += 1
                break
    training = _training_numbers(policy, metadata)
    return {
        "policy": str(policy),
        "task": task.name,
        "engine": "mujoco (classic, CPU)",
        "disturbances": disturbances.model_dump(),
        "episodes": episodes,
        "success_rate": successes / episodes,
        **completion_times(times).rounded(),
        "crashes": crashes,
        "safety_stops": stops,
        "training_simulator": training,
    }


class _SimClock:
    """Simulated time for the runtime: the loop runs as fast as it can, latency stays exact."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _training_numbers(policy: Path, metadata: dict) -> dict | None:
    """The run's last evaluation in its own simulator (metrics.jsonl of the training run,
    whose folder the metadata gives relative to the policy file)."""
    run = metadata.get("training_run")
    if run is None:
        return None
    metrics = policy.parent / run / "metrics.jsonl"
    records = read_records(metrics) if metrics.is_file() else []
    if not records:
        return None
    last = records[-1]
    return {key: last.get(key) for key in ("success_rate", "completion_time_mean_s", "completion_time_std_s")}
