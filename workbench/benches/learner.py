"""`smpc2rl bench learner`: TD3 gradient steps per second, apart from the simulator.

A GPU training run at the paper's settings is bound by its learner (8 updates of batch
8192 per environment step), so the update is what to speed up; this times it alone, for
each learner precision in turn, in one process and on one device, the first precision
listed being the baseline. The replay buffer holds random transitions of the task's
true sizes: an update's cost does not depend on the values. The `transitions_per_s`
column is the ceiling that learner puts on a training run: updates/s divided by the
updates per environment step, times the environments. With `cuda_graph`, each precision
is timed a second time with the update replayed as captured CUDA graphs (on CUDA; the
CPU has no graphs). A variant that fails is reported as a row with its error.

Each precision is timed as asked, also where training would fall back to fp32 (bf16 on a
CPU without native bf16: `rl.precision`), so the bench shows what the fallback saves;
the `training_runs_as` column says which precision a training run uses on this device.
"""

from __future__ import annotations

import json
import tempfile
from datetime import UTC, datetime
from pathlib import Path

import torch

from rl.agent import TD3Agent
from rl.precision import Precision, effective_precision
from rl.trainer import Trainer, synced_clock
from tasks.registry import make_task
from workbench.benches.sim import append_row, device_name
from workbench.pipeline.training import td3_config
from workbench.presets import Preset

WARMUP_UPDATES = 10


def _fill_with_random_transitions(agent: TD3Agent, count: int) -> None:
    data = agent.replay.online.data
    batch = {name: torch.randn((count, *tensor.shape[1:]), device=tensor.device) for name, tensor in data.items()}
    batch["action"] = batch["action"].clamp(-1.0, 1.0)
    batch["reward"] = -(torch.rand(count, device=batch["reward"].device) > 0.01).float()
    batch["terminated"] = (torch.rand(count, device=batch["terminated"].device) < 0.01).float()
    batch["discount"] = torch.full((count,), agent.config.gamma, device=batch["discount"].device)
    agent.replay.online.add(batch)


def bench_learner(
    preset: Preset,
    precisions: list[Precision],
    updates: int,
    out: str | None,
    batch_size: int | None = None,
    device: str | None = None,
    cuda_graph: bool = False,
) -> list[dict]:
    on_cuda = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu")).type == "cuda"
    graphs = (False, True) if cuda_graph and on_cuda else (False,)
    rows = []
    for precision in precisions:
        for graph in graphs:
            try:
                row = _bench_variant(preset, precision, graph, updates, batch_size, device)
            except (RuntimeError, FloatingPointError) as error:  # one variant failing is a row, not the end
                row = {"preset": preset.name, "precision": precision, "cuda_graph": graph, "error": str(error)[:500]}
            row = {"date": datetime.now(UTC).date().isoformat(), **row}
            print(json.dumps(row), flush=True)
            append_row(out, row)
            rows.append(row)
    return rows


def _bench_variant(
    preset: Preset, precision: Precision, graph: bool, updates: int, batch_size: int | None, device: str | None
) -> dict:
    config = td3_config(preset, batch_size=batch_size, precision=precision, cuda_graph=graph)
    buffer_size = 4 * config.batch_size  # the update's cost does not depend on the capacity
    # recovery_fraction off: where a batch's rows come from does not change an update's cost
    small = config.model_copy(
        update={"num_envs": 1, "eval_episodes": 1, "buffer_size": buffer_size, "recovery_fraction": 0.0}
    )
    with tempfile.TemporaryDirectory() as folder:
        agent = Trainer(make_task(preset.task, preset.task_config), small, Path(folder), device=device).agent
    agent.precision = precision  # timed as asked, not as the fallback would run it
    _fill_with_random_transitions(agent, buffer_size)
    for _ in range(WARMUP_UPDATES):  # with graph, these capture it
        agent.update(mixing=False)
    started = synced_clock(agent.device)
    for _ in range(updates):
        metrics = agent.update(mixing=False)
    seconds = synced_clock(agent.device) - started
    if not all(torch.isfinite(value).all() for value in metrics.values()):
        raise FloatingPointError(f"precision={precision}: an update produced a non-finite loss or Q value")
    per_s = updates / seconds
    return {
        "preset": preset.name,
        "task": preset.task,
        "device": device_name("mujoco", agent.device),
        "precision": precision,
        "training_runs_as": effective_precision(precision, agent.device),
        "cuda_graph": agent.captured is not None,
        "batch_size": config.batch_size,
        "critic_hidden": list(config.critic_hidden),
        "actor_hidden": list(config.actor_hidden),
        "updates": updates,
        "updates_per_s": round(per_s, 1),
        "ms_per_update": round(1000.0 / per_s, 2),
        "transitions_per_s_ceiling": round(per_s / config.gradient_steps * config.num_envs),
    }
