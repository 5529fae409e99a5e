"""`smpc2rl bench top-speed`: how far the frozen walking controller carries the robot at full command.

A task's completion time has a floor set by the robot, not by the planner or the
policy: the delta action moves the base-velocity command by at most its acceleration
bound per step and clips it at its velocity bound (`tasks.robots.base`), and the frozen
low-level controller turns that command into steps. Here the robot starts standing, as
an episode does, and the command is driven to its bound along a direction of the base
frame (forward, sideways, diagonal: both axes at their bound), arm held; the row gives
the base's planar distance from its start at each time and its steady speed. The
fastest direction's curve is a lower bound on the time any controller needs to move
the base a given distance (a goal at d m, success within r: the curve's time at d - r).
"""

from __future__ import annotations

import json
from datetime import UTC, datetime

import torch

from tasks.env import Env
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from workbench.benches.sim import append_row

DIRECTIONS = {"forward": (1.0, 0.0), "sideways": (0.0, 1.0), "diagonal": (1.0, 1.0)}
REPORT_EVERY_S = 0.2  # ten control steps
# The steady speed is read over the last second of the run: the command ramps to its bound
# within half a second and the gait settles within about a second more.
STEADY_WINDOW_S = 1.0


def distance_curve(task_name: str, direction: tuple[float, float], seconds: float, seed: int = 0) -> list[float]:
    """The base's planar distance from its start after each control step."""
    env = Env(make_task(task_name), "mujoco", nworld=1, seed=seed)
    env.reset()
    action = torch.zeros(1, env.action_size, dtype=torch.float32)
    action[0, 0], action[0, 1] = direction
    start = env.sensor("base_pos")[0, :2].clone()
    curve = []
    for _ in range(round(seconds / CONTROL_DT)):
        env.step(action, observe=False)
        curve.append(float((env.sensor("base_pos")[0, :2] - start).norm()))
    return curve


def bench_top_speed(task_name: str, seconds: float, out: str | None) -> dict:
    if seconds <= STEADY_WINDOW_S + REPORT_EVERY_S:
        raise ValueError(f"--seconds={seconds:g} must be > {STEADY_WINDOW_S + REPORT_EVERY_S:g} (the steady window)")
    rows = {}
    every = round(REPORT_EVERY_S / CONTROL_DT)
    window = round(STEADY_WINDOW_S / CONTROL_DT)
    for name, direction in DIRECTIONS.items():
        curve = distance_curve(task_name, direction, seconds)
        rows[name] = {
            f"distance_m_every_{REPORT_EVERY_S:g}_s": [
                round(curve[i - 1], 3) for i in range(every, len(curve) + 1, every)
            ],
            "steady_speed_m_per_s": round((curve[-1] - curve[-1 - window]) / STEADY_WINDOW_S, 3),
        }
    row = {"date": datetime.now(UTC).strftime("%Y-%m-%d"), "task": task_name, "seconds": seconds, **rows}
    print(json.dumps(row))
    append_row(out, row)
    return row
