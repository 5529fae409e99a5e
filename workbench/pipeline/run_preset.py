"""`smpc2rl run-preset`: one preset from check to report, headless and resumable.

Stages, each writing into the run folder (default `runs/preset-<name>-<hash>/`):
teacher (SMPC episodes on a plant), dataset (tiled collection), train (TD3 with the
expert data), eval (the policy, with one record per episode in `eval_episodes.jsonl`,
`rl.episodes`), export (ONNX), sim2sim (the exported policy through the deployment
runtime), then the report. A stage whose output already exists for the same preset hash
and budget is skipped, so rerunning the command resumes; collection and training resume
inside their stage as well. The preset's thresholds decide the exit code.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import torch

from costs.registry import cost_model
from deploy.export import export_policy
from deploy.sim2sim import Disturbances, sim2sim
from rl.dataset import load_manifest
from rl.run import TrainingRun, evaluate_checkpoint
from tasks.files import read_document, write_atomic
from tasks.records import read_records
from tasks.registry import make_task
from tasks.sim import Backend
from workbench.collection.collect import CollectSettings, collect
from workbench.pipeline.budgets import BUDGETS, Budget
from workbench.pipeline.report import write_report
from workbench.pipeline.training import refuse_recovery_training, train_preset
from workbench.planning.loop import PlanningLoop
from workbench.planning.sim_spec import CPU_SIM, SimSpec
from workbench.presets import Preset

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Verdict:
    name: str
    required: float
    measured: float | None
    passed: bool


def run_preset(
    preset: Preset,
    budget_name: str,
    out: Path,
    sim: SimSpec = CPU_SIM,
    train_wall_s: float | None = None,
    samples: int | None = None,
    train_steps: int | None = None,
) -> tuple[dict, list[Verdict]]:
    """Run (or resume) every stage; with `train_wall_s` this call's training stops after that
    long and the later stages judge the checkpoint reached so far (`training.complete`).
    `samples` replaces the budget's dataset size (the paper's Q2: how much expert data a
    task needs); the dataset and everything after it are keyed by it, the teacher is not.
    `train_steps` replaces the budget's environment steps: a larger number trains the
    folder's policy on from where it stopped (a task that needs longer than its budget).
    `sim` is where the teacher and the collection plan; training and evaluation run on its
    backend."""
    if budget_name not in BUDGETS:
        raise ValueError(f"budget={budget_name!r} must be one of {', '.join(BUDGETS)}")
    for name, value in (("samples", samples), ("train_steps", train_steps)):
        if value is not None and value < 1:
            raise ValueError(f"{name}={value} must be >= 1")
    refuse_recovery_training(preset, "run-preset")
    budget = BUDGETS[budget_name]
    budget = replace(budget, samples=samples or budget.samples, train_steps=train_steps or budget.train_steps)
    out.mkdir(parents=True, exist_ok=True)
    key = {"preset_hash": preset.content_hash, "budget": budget_name, "backend": sim.backend, **sim.rollout.record()}
    data_key = {**key, "target_samples": budget.samples}
    _refuse_other_dataset_size(out / "dataset.done.json", data_key)
    write_atomic(out / "preset.json", preset.model_dump_json(indent=2) + "\n")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # MuJoCo's pool owns the cores, as in the CLI
    try:
        teacher = _stage(out / "teacher.json", key, lambda: _teacher(preset, budget, sim))
        dataset = out / "dataset"
        _stage(out / "dataset.done.json", data_key, lambda: _collect(preset, budget, sim, dataset))
        run = out / "train"
        train_key = {**data_key, "target_env_steps": budget.train_steps}
        training = _stage(
            out / "train.done.json", train_key, lambda: _train(preset, dataset, run, budget, sim.backend, train_wall_s)
        )
        checkpoint = _chosen_policy(run)
        policy = evaluate_checkpoint(
            checkpoint, budget.eval_episodes, sim.backend, episodes_out=out / "eval_episodes.jsonl"
        )
        write_atomic(out / "eval.json", json.dumps({**key, **policy}, indent=1))
        exported = export_policy(checkpoint, "onnx")
        policy_key = {**data_key, "policy_env_steps": training["env_steps"]}  # a resumed training re-checks
        check = _stage(
            out / "sim2sim.json", policy_key, lambda: sim2sim(exported, budget.sim2sim_episodes, Disturbances())
        )
    finally:
        torch.set_num_threads(threads)
    verdicts = _verdicts(preset, teacher, policy)
    report = {
        **key,
        "preset": preset.name,
        "task": preset.task,
        "budget_settings": asdict(budget),
        "train_wall_s": train_wall_s,
        "teacher": teacher,
        "dataset": load_manifest(dataset).statistics.summary(),
        "training": training,
        "policy": {k: v for k, v in policy.items() if k not in key},
        "sim2sim": check,
        "thresholds": [asdict(v) for v in verdicts],
        "passed": all(v.passed for v in verdicts),
    }
    write_report(out, report, run / "metrics.jsonl")
    return report, verdicts


def _stage(path: Path, key: dict, work: Callable[[], dict]) -> dict:
    """Run a stage unless its output exists for the same key; return its output. An output
    saying `complete: false` (training stopped by its wall clock) is returned, not kept."""
    if path.exists():
        saved = json.loads(read_document(path))
        if all(saved.get(k) == v for k, v in key.items()):
            log.info("run-preset: %s exists for this preset and budget; skipped", path.name)
            return saved
    result = {**key, **work()}
    if result.get("complete", True):
        write_atomic(path, json.dumps(result, indent=1))
    return result


def _refuse_other_dataset_size(done: Path, data_key: dict) -> None:
    """A run folder holds one dataset and the training on it: asking the same folder for
    another size would train on top of a policy from the first (make an ablation's own)."""
    if not done.exists():
        return
    saved = json.loads(read_document(done))
    earlier = saved.get("target_samples")
    same_preset = saved.get("preset_hash") == data_key["preset_hash"]
    if same_preset and earlier is not None and earlier != data_key["target_samples"]:
        raise ValueError(
            f"samples={data_key['target_samples']}: {done.parent} holds a dataset of {earlier} target samples "
            "and its training; give this size its own --out"
        )


def _chosen_policy(run: Path) -> Path:
    """The best policy the training evaluated (`best.pt`), re-measured on other seeds here;
    the last checkpoint where a run predates best.pt."""
    best = run / "best.pt"
    return best if best.exists() else run / "checkpoint.pt"


def _teacher(preset: Preset, budget: Budget, sim: SimSpec) -> dict:
    loop = PlanningLoop(
        make_task(preset.task, preset.task_config),
        cost_model(preset.task, preset.weights),
        preset.planner,
        sim,
        parallel=min(budget.teacher_parallel, budget.teacher_episodes),
    )
    stats = loop.run(budget.teacher_episodes)
    return {**stats.summary(), "completion_times_s": stats.completion_times_s}


def _collect(preset: Preset, budget: Budget, sim: SimSpec, dataset: Path) -> dict:
    settings = CollectSettings(samples=budget.samples, tiles=budget.tiles, sim=sim)
    manifest = collect(preset, settings, dataset)
    return {"samples": manifest.samples}


def _train(preset: Preset, dataset: Path, run: Path, budget: Budget, backend: Backend, wall_s: float | None) -> dict:
    result = train_preset(
        preset, TrainingRun(run, budget.train_steps, dataset=dataset, backend=backend, max_wall_s=wall_s)
    )
    records = read_records(run / "metrics.jsonl")
    last = records[-1] if records else {}
    return {
        "env_steps": result["env_steps"],
        "complete": result["complete"],
        **{f"last_call_{name}": last.get(name) for name in ("env_steps_per_s", "gradient_steps_per_s", "wall_s")},
    }


def _verdicts(preset: Preset, teacher: dict, policy: dict) -> list[Verdict]:
    thresholds = preset.thresholds
    verdicts = []
    if thresholds.teacher_success is not None:
        measured = teacher["success_rate"]
        verdicts.append(
            Verdict("teacher_success", thresholds.teacher_success, measured, measured >= thresholds.teacher_success)
        )
    if thresholds.policy_success is not None:
        measured = policy["policy_success_rate"]
        verdicts.append(
            Verdict("policy_success", thresholds.policy_success, measured, measured >= thresholds.policy_success)
        )
    if thresholds.policy_time_ratio is not None:
        policy_time, teacher_time = policy["policy_completion_time_mean_s"], teacher["completion_time_mean_s"]
        ratio = policy_time / teacher_time if policy_time and teacher_time else None
        passed = ratio is not None and ratio <= thresholds.policy_time_ratio
        verdicts.append(Verdict("policy_time_ratio", thresholds.policy_time_ratio, ratio, passed))
    return verdicts
