"""Training and evaluation runs: a task, its TD3 settings and an expert dataset -> a run folder.

A run folder holds `checkpoint.pt` (everything needed to resume), `best.pt` (the best
evaluated policy so far, without buffer), `metrics.jsonl` (one line per evaluation), the
same curves as TensorBoard event files (`rl.curves`) and `run.json` (the settings, the
dataset, the teacher's numbers and the caller's provenance, such as the preset they came
from). Calling `train` again on the same folder resumes from its checkpoint and trains up
to the new step count, so a long run can be split into several shorter ones.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from rl.config import TD3Config
from rl.dataset import Manifest, joined_replays, load_manifest, load_replay
from rl.distributed import SINGLE, Group
from rl.episodes import EpisodeLog, slow_tail
from rl.evaluation import evaluate
from rl.networks import Actor
from rl.provenance import physics_changes
from rl.trainer import Trainer
from tasks import episode_starts
from tasks.env import Env
from tasks.files import read_document, write_atomic
from tasks.ranges import merged, widened
from tasks.registry import make_task
from tasks.sim import Backend

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainingRun:
    """One TD3 run's data, folder and limits, apart from its TD3 settings: built once by
    the caller (a command's flags, a preset pipeline, an ablation cell) and passed whole.

    `dataset`: the expert data (None: none); `recovery`: a second dataset of the same
    teacher, planned from states a policy visited (`collect --from-policy`), joined to the
    expert buffer (the teacher's numbers stay the first dataset's), or, with
    `training.recovery_fraction`, kept in a buffer of its own that outlives the phase-out.
    Under torchrun, `group` and `device` are this rank's (`rl.distributed.from_torchrun`). `progress`: the
    bar on stderr (off where several runs share one terminal)."""

    out: Path
    env_steps: int
    dataset: Path | None = None
    recovery: Path | None = None
    backend: Backend = "mujoco"
    device: str | None = None
    seed: int = 0
    max_wall_s: float | None = None
    group: Group = SINGLE
    progress: bool = True


def train(
    task_name: str, task_config: dict, config: TD3Config, run: TrainingRun, provenance: dict | None = None
) -> dict:
    """Train into `run.out` (resuming its checkpoint); returns the last update's metrics plus
    `env_steps` and `complete` (False when `run.max_wall_s` ended the call first).
    `provenance` (where the settings came from, e.g. the preset's name and hash) is
    recorded in `run.json` as given."""
    out, dataset, recovery, group = run.out, run.dataset, run.recovery, run.group
    clock_started = time.perf_counter()  # `max_wall_s` covers loading the dataset and building the envs
    if recovery is not None and (dataset is None or not config.expert_mixing):
        raise ValueError(
            f"recovery dataset {recovery}: it trains beside the expert data, which this run does not mix in"
        )
    if recovery is None and config.recovery_fraction > 0:
        raise ValueError(f"training.recovery_fraction={config.recovery_fraction} needs a --recovery-dataset")
    expert = load_replay(dataset) if dataset is not None and config.expert_mixing else None
    manifest = load_manifest(dataset) if dataset is not None else None
    recovery_manifest, kept_apart = None, None
    if recovery is not None:
        recovery_manifest = _recovery_manifest(recovery, manifest)
        if config.recovery_fraction > 0:
            kept_apart = load_replay(recovery)  # a buffer of its own, sampled past the phase-out
        else:
            expert = joined_replays(expert, load_replay(recovery))
    teacher = manifest.statistics.summary() if manifest is not None else None
    for folder, recorded in ((dataset, manifest), (recovery, recovery_manifest)):
        changed = physics_changes(recorded.libraries) if recorded is not None else []
        if changed and group.leader:
            log.warning(
                "the dataset %s was collected on other physics than this training runs on (%s): its transitions "
                "may not be what this simulator does from the same states",
                folder,
                ", ".join(changed),
            )
    task = make_task(task_name, task_config)
    trainer = Trainer(
        task,
        config,
        out,
        expert=expert,
        recovery=kept_apart,
        backend=run.backend,
        seed=run.seed,
        device=run.device,
        group=group,
    )
    checkpoint = out / "checkpoint.pt"
    if checkpoint.exists():
        trainer.load(checkpoint)
    out.mkdir(parents=True, exist_ok=True)
    record = {
        **(provenance or {}),
        **trainer.provenance,
        "dataset": str(dataset) if dataset else None,
        "dataset_provenance": _dataset_provenance(manifest) if manifest is not None else None,
        **(
            {"recovery_dataset": str(recovery), "recovery_provenance": _dataset_provenance(recovery_manifest)}
            if recovery_manifest is not None
            else {}
        ),
        "teacher": teacher,
        "config": config.model_dump(mode="json"),
    }
    if group.leader:
        write_atomic(out / "run.json", json.dumps({**record, "learners": group.world_size}, indent=1) + "\n")
    metrics = trainer.train(
        run.env_steps, progress=run.progress, max_wall_s=run.max_wall_s, clock_started=clock_started
    )
    return {**metrics, "env_steps": trainer.env_steps, "complete": not trainer.stopped_early}


def _recovery_manifest(recovery: Path, dataset: Manifest | None) -> Manifest:
    """The recovery dataset's manifest, refused unless it is the dataset's own teacher
    planning from a policy's states."""
    if dataset is None:
        raise ValueError("a recovery dataset joins an expert dataset: give --dataset as well")
    if dataset.policy_starts is not None:
        raise ValueError("the --dataset is itself recovery data: give the teacher's own dataset, then the recovery one")
    manifest = load_manifest(recovery)
    if manifest.policy_starts is None:
        raise ValueError(f"recovery dataset {recovery}: its episodes began at the task's starts, not a policy's")
    if (manifest.task, manifest.preset_hash) != (dataset.task, dataset.preset_hash):
        raise ValueError(
            f"recovery dataset {recovery}: preset {manifest.preset_name} ({manifest.preset_hash}) of "
            f"{manifest.task}, the dataset's is {dataset.preset_name} ({dataset.preset_hash}) of {dataset.task}"
        )
    return manifest


def _dataset_provenance(manifest: Manifest) -> dict:
    return {
        "preset": manifest.preset_name,
        "preset_hash": manifest.preset_hash,
        "seed": manifest.seed,
        "code_version": manifest.code_version,
        "libraries": manifest.libraries,
    }


def load_actor(checkpoint: Path, device: str = "cpu") -> tuple[Actor, dict]:
    state = torch.load(checkpoint, map_location=device, weights_only=False)
    config = TD3Config(**state["config"])
    actor_state = state["actor"]
    observation_size = actor_state["normalizer.mean"].shape[0]
    action_size = actor_state[f"net.{2 * len(config.actor_hidden)}.bias"].shape[0]
    actor = Actor(observation_size, action_size, config.actor_hidden)
    actor.load_state_dict(actor_state)
    return actor.eval(), state


def evaluate_checkpoint(
    checkpoint: Path,
    episodes: int,
    backend: Backend = "mujoco",
    seed: int = 100,
    episodes_out: Path | None = None,
    task_config_changes: dict | None = None,
    widen_ranges: float = 1.0,
) -> dict:
    """The policy's numbers next to the teacher's; with `episodes_out`, also one JSON line
    per episode there and a summary of the slow tail (`rl.episodes`).

    The episodes are `tasks.episode_starts.draw(task, episodes, seed)`, so `smpc2rl plan`
    with the same seed and ranges runs the teacher on the very same ones. By default they
    come from the ranges the policy trained on; `task_config_changes` (merged over the
    checkpoint's task config) and `widen_ranges` evaluate it beyond them."""
    actor, state = load_actor(checkpoint)
    config = merged(state["task_config"], task_config_changes or {})
    task = make_task(state["task"], config)
    if widen_ranges != 1.0:
        task = make_task(state["task"], widened(task.config, widen_ranges))
    starts = episode_starts.draw(task, episodes, seed)
    env = Env(task, backend, nworld=min(episodes, 64), seed=seed)
    log = EpisodeLog()
    result = evaluate(env, actor, episodes, log=log, starts=starts)
    tail = {}
    if episodes_out is not None:
        write_atomic(episodes_out, "".join(json.dumps(r.as_json()) + "\n" for r in log.records))
        tail = {"slow_tail": slow_tail(log.records)}
    run_file = checkpoint.parent / "run.json"
    teacher = json.loads(read_document(run_file)).get("teacher") if run_file.exists() else None
    return {
        "task": task.name,
        "task_config": task.config.model_dump(mode="json"),
        "ranges": "trained" if config == state["task_config"] and widen_ranges == 1.0 else "overridden",
        "seed": seed,
        "checkpoint": checkpoint.name,
        "checkpoint_env_steps": state["env_steps"],
        "episodes": episodes,
        "policy_success_rate": result.success_rate,
        "policy_completion_time_mean_s": result.completion_time_mean_s,
        "policy_completion_time_std_s": result.completion_time_std_s,
        "policy_completion_times_s": list(result.completion_times_s),
        "policy_episode_times_s": [r.time_s if r.success else None for r in log.records],
        "policy_crash_rate": result.crash_rate,
        "teacher_success_rate": teacher["teacher_success_rate"] if teacher else None,
        "teacher_completion_time_mean_s": teacher["completion_time_mean_s"] if teacher else None,
        "teacher_completion_time_std_s": teacher["completion_time_std_s"] if teacher else None,
        **tail,
    }
