"""`smpc2rl bench agree`: do classic MuJoCo and MuJoCo Warp simulate a task alike?

A dataset collected on one engine trains a policy deployed against the other (training
on warp, sim-to-sim on classic MuJoCo), and MuJoCo Warp's users report CPU/GPU mismatches
and regressions after upgrades. This runs one episode start on both engines with the
same action sequences — random (piecewise constant, as a spline planner's are) and the
SMPC teacher's, planned on classic MuJoCo — and reports how far the key points (every
world-position sensor: base, hands, object) drift apart over time, how often the two
agree on the contact mode, and whether the SMPC, planning once from that start on each
engine with the same seed, picks the same first actions. Warp runs on the GPU where
there is one and on the CPU device otherwise.
"""

from __future__ import annotations

import json
import platform
from datetime import UTC, datetime

import mujoco
import torch

from costs.registry import cost_model
from rl.provenance import library_versions
from tasks import episode_starts
from tasks.env import Env
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from workbench.benches.sim import append_row
from workbench.planning.loop import PlanningLoop
from workbench.planning.sim_spec import SimSpec
from workbench.planning.smpc import PlannerConfig

RANDOM_HOLD_STEPS = 10  # a random action is held this long (one spline segment's worth)
REPORT_EVERY_S = 0.5


def random_actions(steps: int, size: int, seed: int) -> torch.Tensor:
    """(steps, size) actions in [-1, 1], each held for `RANDOM_HOLD_STEPS`."""
    generator = torch.Generator().manual_seed(seed)
    segments = -(-steps // RANDOM_HOLD_STEPS)
    held = torch.rand(segments, size, generator=generator) * 2 - 1
    return held.repeat_interleave(RANDOM_HOLD_STEPS, dim=0)[:steps]


def teacher_actions(task_name: str, start: torch.Tensor, steps: int, config: PlannerConfig, seed: int) -> torch.Tensor:
    """The actions the SMPC executes from `start` on classic MuJoCo, replan after replan."""
    task = make_task(task_name)
    loop = PlanningLoop(task, cost_model(task_name), config, SimSpec("mujoco"), 1, seed)
    loop.restart(torch.arange(1), start)
    actions = []
    while len(actions) < steps:
        plan = loop.smpc.plan(loop.plant.get_state())
        for step in range(config.execution_steps):
            action = plan.actions[:, step]
            loop.plant_step(action)
            actions.append(action[0].clone())
    return torch.stack(actions[:steps])


def replay(task_name: str, start: torch.Tensor, actions: torch.Tensor, device: str | None) -> dict:
    """Both engines from `start` through `actions`: key-point gaps over time and the
    share of steps whose contact modes agree."""
    task = make_task(task_name, {"observation_noise": 0.0})
    engines = [Env(task, "mujoco", 1, seed=0), Env(task, "warp", 1, seed=0, device=device)]
    for env in engines:
        env.start(start)
    sensors = engines[0].position_sensors()
    gaps, same_mode = [], 0
    for action in actions:
        results = [env.step(action[None]) for env in engines]
        same_mode += int(results[0].contact_mode[0] == results[1].contact_mode[0])
        points = [torch.cat([env.sensor(name)[0].double().cpu() for name in sensors]) for env in engines]
        gaps.append(float((points[0] - points[1]).reshape(-1, 3).norm(dim=1).max()))
    every = max(1, round(REPORT_EVERY_S / CONTROL_DT))
    return {
        "steps": len(gaps),
        "key_points": list(sensors),
        "max_key_point_gap_m": round(max(gaps), 6),
        "key_point_gap_m_at_s": {
            f"{(i + 1) * CONTROL_DT:.2f}": round(gaps[i], 6) for i in range(every - 1, len(gaps), every)
        },
        "contact_mode_agreement": round(same_mode / len(gaps), 4),
        "warp_device": str(engines[1].device),
    }


def first_plan_gap(task_name: str, start: torch.Tensor, config: PlannerConfig, seed: int, device: str | None) -> dict:
    """Plan once from `start` on each engine with the same seed: do they choose alike?"""
    plans = []
    for backend in ("mujoco", "warp"):
        task = make_task(task_name)
        loop = PlanningLoop(task, cost_model(task_name), config, SimSpec(backend, device), 1, seed, capture=False)
        loop.restart(torch.arange(1, device=loop.plant.device), start)
        plans.append(loop.smpc.plan(loop.plant.get_state()))
    actions = [plan.actions[0, : config.execution_steps].double().cpu() for plan in plans]
    costs = [plan.costs[0].double().cpu() for plan in plans]
    finite = torch.isfinite(costs[0]) & torch.isfinite(costs[1])
    cost_gap = (costs[0] - costs[1]).abs()[finite] / costs[0].abs()[finite].clamp_min(1e-9)
    return {
        "same_elite": int(plans[0].elite[0]) == int(plans[1].elite[0]),
        "executed_action_max_abs_gap": round(float((actions[0] - actions[1]).abs().max()), 6),
        "rollout_cost_max_relative_gap": round(float(cost_gap.max()), 6) if cost_gap.numel() else None,
    }


def bench_agree(
    task_name: str,
    steps: int,
    seed: int = 0,
    config: PlannerConfig | None = None,
    device: str | None = None,
    out: str | None = None,
) -> dict:
    config = config or PlannerConfig(samples_per_tile=32)  # the CPU presets' K
    start = episode_starts.draw(make_task(task_name), 1, seed)
    size = make_task(task_name).robot.limits.size
    random = replay(task_name, start, random_actions(steps, size, seed), device)
    teacher = teacher_actions(task_name, start, steps, config, seed)
    row = {
        "bench": "agree",
        "task": task_name,
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
        "warp_device": random.pop("warp_device"),
        "host": platform.processor() or platform.machine(),
        "mujoco": mujoco.__version__,
        "mujoco_warp": library_versions()["mujoco-warp"],
        "warp": library_versions()["warp-lang"],
        "seed": seed,
        "samples_per_tile": config.samples_per_tile,
        "random": random,
        "teacher": _without_device(replay(task_name, start, teacher, device)),
        "first_plan": first_plan_gap(task_name, start, config, seed, device),
    }
    append_row(out, row)
    print(json.dumps(row, indent=1))
    return row


def _without_device(result: dict) -> dict:
    result.pop("warp_device")
    return result
