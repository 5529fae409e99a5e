"""Per-episode records of an evaluation, to see where a policy's slow tail comes from.

A mean completion time hides why some episodes take 8 s and others 2 s. For each
episode this keeps how close the task's object came to its goal and when, when the
object last moved, and which robot parts touched it. On box push these show that the
policy's slow and failed episodes shove the box past the goal or just short of it and
then stand still instead of walking round it (docs/BENCHMARKS.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from statistics import median_high

import torch

from tasks.base import ContactMode
from tasks.env import Env, StepResult
from tasks.robots.base import CONTROL_DT

MOVING_M_PER_S = 0.05
"""Slower than this, the object counts as standing still."""
MOST_OF_THE_WAY = 0.8


@dataclass(frozen=True)
class EpisodeRecord:
    success: bool
    crashed: bool
    time_s: float
    """When it ended: success, crash or the time limit."""
    start_distance_m: float
    """Object (the robot's base where a task has none) to goal, in the floor plane."""
    min_distance_m: float
    min_distance_at_s: float
    most_of_the_way_at_s: float | None
    """When the object had first covered `MOST_OF_THE_WAY` of its start distance."""
    end_distance_m: float
    object_last_moved_s: float | None
    contact_share: dict[str, float]
    """Share of the episode's steps with each contact mode (none, arm, legs, body, mixed)."""

    def as_json(self) -> dict:
        return asdict(self)


class EpisodeLog:
    """Fed by `rl.evaluation.evaluate` batch by batch; statistics stay on the device until a
    batch ends, as evaluate's own outcomes do."""

    def __init__(self) -> None:
        self.records: list[EpisodeRecord] = []

    def begin(self, env: Env) -> None:
        self._sensor = f"{env.task.object_body}_pos" if env.task.object_body else "base_pos"
        self._previous = self._position(env)
        self._start = self._distance(env, self._previous)
        self._min = self._start.clone()
        self._min_step = torch.zeros(env.nworld, dtype=torch.long, device=env.device)
        self._end = self._start.clone()
        self._near_step = torch.full((env.nworld,), -1, dtype=torch.long, device=env.device)
        self._moved_step = torch.full((env.nworld,), -1, dtype=torch.long, device=env.device)
        self._modes = torch.zeros(env.nworld, len(ContactMode), device=env.device)

    def step(self, env: Env, result: StepResult, running: torch.Tensor) -> None:
        """After one step of the worlds that were `running` before it."""
        position = self._position(env)
        distance = self._distance(env, position)
        closer = running & (distance < self._min)
        self._min = torch.where(closer, distance, self._min)
        self._min_step = torch.where(closer, env.steps, self._min_step)
        self._end = torch.where(running, distance, self._end)
        near = running & (self._near_step < 0) & (distance <= (1 - MOST_OF_THE_WAY) * self._start)
        self._near_step = torch.where(near, env.steps, self._near_step)
        speed = (position - self._previous).norm(dim=1) / CONTROL_DT
        self._moved_step = torch.where(running & (speed > MOVING_M_PER_S), env.steps, self._moved_step)
        self._modes += torch.nn.functional.one_hot(result.contact_mode, len(ContactMode)) * running[:, None]
        self._previous = position

    def end(self, batch: int, ended_step: torch.Tensor, won: torch.Tensor, crashed: torch.Tensor) -> None:
        """The batch's first `batch` worlds are its episodes; `ended_step` is when each ended."""
        rows = zip(
            won[:batch].tolist(),
            crashed[:batch].tolist(),
            ended_step[:batch].tolist(),
            self._start[:batch].tolist(),
            self._min[:batch].tolist(),
            self._min_step[:batch].tolist(),
            self._near_step[:batch].tolist(),
            self._end[:batch].tolist(),
            self._moved_step[:batch].tolist(),
            self._modes[:batch].tolist(),
            strict=True,
        )
        for success, crash, steps, start, closest, closest_step, near, end, moved, modes in rows:
            total = max(sum(modes), 1.0)
            self.records.append(
                EpisodeRecord(
                    success=success,
                    crashed=crash,
                    time_s=steps * CONTROL_DT,
                    start_distance_m=start,
                    min_distance_m=closest,
                    min_distance_at_s=closest_step * CONTROL_DT,
                    most_of_the_way_at_s=near * CONTROL_DT if near >= 0 else None,
                    end_distance_m=end,
                    object_last_moved_s=moved * CONTROL_DT if moved >= 0 else None,
                    contact_share={
                        mode.name.lower(): count / total for mode, count in zip(ContactMode, modes, strict=True)
                    },
                )
            )

    def _position(self, env: Env) -> torch.Tensor:
        return env.sensor(self._sensor)[:, :2].clone()

    def _distance(self, env: Env, position: torch.Tensor) -> torch.Tensor:
        return (position - env.goal[:, :2]).norm(dim=1)


def slow_tail(records: list[EpisodeRecord]) -> dict:
    """The failed episodes and those slower than twice the median success, against the
    rest: when the object was most of the way there, how close it came and when."""
    times = [r.time_s for r in records if r.success]
    limit = 2 * median_high(times) if times else 0.0
    tail = [r for r in records if not r.success or r.time_s > limit]

    def median(values: list[float]) -> float | None:
        return median_high(values) if values else None

    def summary(group: list[EpisodeRecord]) -> dict:
        return {
            "episodes": len(group),
            "failed": sum(not r.success for r in group),
            "median_time_s": median([r.time_s for r in group]),
            "median_most_of_the_way_at_s": median(
                [r.most_of_the_way_at_s for r in group if r.most_of_the_way_at_s is not None]
            ),
            "median_min_distance_m": median([r.min_distance_m for r in group]),
        }

    rest = [r for r in records if r.success and r.time_s <= limit]
    return {"slower_than_s": limit, "tail": summary(tail), "rest": summary(rest)}
