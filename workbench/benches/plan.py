"""`smpc2rl bench plan`: how fast interactive planning runs, against bare physics.

For one tile at the given settings it reports the mean replan time, the real-time
factor of the closed loop (N_e executed steps of plant time per replan plus their
execution), and the ratio of the bare physics time for the same number of steps
(K worlds x T steps x substeps, stepping only) to the replan time: 1.0 would mean the
planner costs nothing beyond physics. `--eager` turns off the CUDA graphs of the control
step and of the plant's step, the baseline they are measured against (and on the CPU
the same baseline for `--compile-step`, so the two flags do not go together);
`--rollout-iterations` caps the solver in the sample worlds (see `PlanningLoop`).

`--tiles M --record` times the replan the way tiled collection runs it (M x K worlds,
the first N_e steps observed and kept): its `samples_per_h_bound` is the collection rate
if the collector's own bookkeeping cost nothing, which splits a collection rate's gap
to the physics bound into planner and collector.
"""

from __future__ import annotations

import json
import statistics
import time
from datetime import UTC, datetime

import torch

from costs.registry import cost_model
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from workbench.benches.sim import append_row, device_name
from workbench.planning.loop import PlanningLoop
from workbench.planning.sim_spec import SimSpec, sample_world_physics
from workbench.planning.smpc import PlannerConfig


def bench_plan(
    task_name: str,
    sim: SimSpec,
    config: PlannerConfig,
    replans: int,
    out: str | None,
    capture: bool = True,
    tiles: int = 1,
    record: bool = False,
) -> dict:
    loop = PlanningLoop(
        make_task(task_name),
        cost_model(task_name),
        config,
        sim,
        parallel=tiles,
        capture=capture,
    )
    plant, smpc = loop.plant, loop.smpc
    smpc.plan(plant.get_state(), record=record)  # compile / capture / warm caches
    plan_times, loop_times = [], []
    for _ in range(replans):
        started = time.perf_counter()
        plan = smpc.plan(plant.get_state(), record=record)
        for step in range(config.execution_steps):
            loop.plant_step(plan.actions[:, step])
        plant.sim.synchronize()
        loop_times.append(time.perf_counter() - started)
        plan_times.append(plan.seconds)
    rollouts = loop.rollouts.sim
    substeps = loop.rollouts.physics_substeps
    rollouts.synchronize()
    started = time.perf_counter()
    for _ in range(config.horizon_steps):
        rollouts.step(substeps)
    rollouts.synchronize()
    physics = time.perf_counter() - started
    plan_time = statistics.fmean(plan_times)
    row = {
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
        "task": task_name,
        "backend": sim.backend,
        "device": device_name(sim.backend, plant.device),
        "control_step": _control_step(sim, capture, plant.device),
        "tiles": tiles,
        "recorded": record,
        "samples_per_tile": config.samples_per_tile,
        "horizon_steps": config.horizon_steps,
        "execution_steps": config.execution_steps,
        **sample_world_physics(loop.rollouts.model, loop.rollouts.physics_substeps),
        "replan_ms": round(1000 * plan_time, 2),
        "bare_physics_ms": round(1000 * physics, 2),
        "physics_to_replan_ratio": round(physics / plan_time, 3),
        "real_time_factor": round(config.execution_steps * CONTROL_DT / statistics.fmean(loop_times), 3),
        "samples_per_h_bound": round(tiles * config.execution_steps * 3600 / plan_time),
    }
    print(json.dumps(row))
    append_row(out, row)
    return row


def _control_step(sim: SimSpec, capture: bool, device: torch.device) -> str:
    """How the sample worlds' control step ran: recorded as a CUDA graph, compiled, or eager."""
    if not capture:
        return "eager"
    if device.type == "cuda":
        return "captured"
    return "compiled" if sim.compile_step else "eager"
