"""Run figures' grids: every cell and seed as an ordinary collect / train / eval.

Layout under the figure's folder `out`:

- `grid.json`: the figure, preset, budget, seeds, backend and sample worlds' rollout
  options the folder was made for;
- `cells/<cell>/seed-<s>/`: `preset.json` (the cell's preset variant: the base preset
  with the cell's weight, planner, contact-filter and training overrides),
  `result.json` (its numbers; written last, so it is the cell's done marker) and, for
  q1, the evaluation's episodes;
- `progress.json`: cells done of cells planned, and what runs now (the page reads it);
- `results.jsonl`, the figure's PNG and `report.md` (`workbench.experiments.ablations.report`).

Datasets and training runs live in a store (`out` itself unless given), keyed by the
settings that make them: `datasets/<id>/` by task, weights, planner, size, tiles, seed,
backend, the sample worlds' rollout options and the contact filter (each where set);
`runs/<id>/` by the cell's effective TD3 settings, its dataset, steps, seed and
backend. So cells (and figures sharing a store) that need the same dataset or the
same training run share it, and a rerun skips what is finished and resumes the rest:
collection resumes its dataset folder, training its `checkpoint.pt`. Each dataset and
run folder is built under an exclusive file lock, so cells running side by side
(`workers` > 1, or two figures on one store) wait for a shared one instead of racing.
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from rl.completion import completion_times
from rl.dataset import load_manifest
from rl.run import TrainingRun, evaluate_checkpoint
from tasks import episode_starts
from tasks.files import read_document, write_atomic
from tasks.locks import folder_lock
from tasks.logs import configure_logging, project_level
from tasks.progress import Progress, write_progress
from tasks.records import read_records
from workbench.collection.collect import CollectSettings, TeacherStalled, collect
from workbench.experiments.ablation_budgets import AblationBudget
from workbench.experiments.ablations.figures import Cell, Figure, build_figure
from workbench.experiments.ablations.teacher import EVALUATION_WORLDS, teacher_on_episodes
from workbench.pipeline.training import refuse_recovery_training, td3_config, train_preset
from workbench.planning.sim_spec import SimSpec
from workbench.presets import Preset

logger = logging.getLogger(__name__)

DATASET_SEED = 0  # one dataset per setting, shared by every training seed (as in the paper)
EVAL_SEED = 100  # `smpc2rl eval`'s default; block b of an evaluation uses EVAL_SEED + b
EVALUATIONS_PER_CHECKPOINT = 2  # a killed training loses at most two curve points


@dataclass
class _Grid:
    """One figure's folder in a run: its figure, the jobs (cell, seed) it plans, its progress."""

    figure: Figure
    out: Path
    jobs: list[tuple[Cell, int]]
    progress: _Progress
    overall: _Progress | None = None  # the whole run's, when it runs several figures

    def progresses(self) -> list[_Progress]:
        return [self.progress] + ([self.overall] if self.overall else [])


def run_grids(
    figure_names: list[str],
    preset: Preset,
    budget: AblationBudget,
    budget_name: str,
    seeds: int,
    sim: SimSpec,
    outs: list[Path],
    store: Path,
    workers: int = 1,
    overall: Path | None = None,
) -> list[tuple[Figure, list[dict]]]:
    """Run (or resume) every cell of each figure for seeds 0..seeds-1 (figure i into
    `outs[i]`) on one store, `workers` cells at a time (each in its own process, one torch
    thread); returns each figure with one result per cell and seed, in grid order. The
    figures' cells are scheduled together: one pool keeps both cores busy where a figure
    alone would leave one idle (an odd cell count, a cell waiting for a run another figure
    is training).
    Each distinct training run is scheduled once, before the cells that only reuse it.
    `overall` is a progress file counting the cells of every figure together."""
    if seeds < 1:
        raise ValueError(f"seeds={seeds} must be >= 1")
    if workers < 1:
        raise ValueError(f"workers={workers} must be >= 1")
    if len(outs) != len(figure_names):
        raise ValueError(f"{len(figure_names)} figures but {len(outs)} folders: give one folder per figure")
    refuse_recovery_training(preset, "ablate")
    grids = [
        _plan(name, preset, budget, budget_name, seeds, sim, out) for name, out in zip(figure_names, outs, strict=True)
    ]
    if overall is not None:
        total = _Progress(overall, sum(len(grid.jobs) for grid in grids))
        for grid in grids:
            grid.overall = total
    first, reusing, claimed = [], [], set()
    for grid in grids:
        for cell, seed in grid.jobs:
            if _done_marker(grid.out, cell, seed).exists():
                for progress in grid.progresses():
                    progress.finished(None)
                continue
            run = _run_folder_of(grid.figure, cell, seed, preset, budget, sim, store)
            (reusing if run in claimed else first).append((grid, cell, seed))
            claimed.add(run)
    for batch in (first, reusing):
        if workers == 1:
            for grid, cell, seed in batch:
                name, out = grid.figure.name, grid.out
                result = _cell_job(name, cell.name, seed, preset, budget, sim, out, store, grid.progress)
                _finished(grid, cell, seed, result)
        elif batch:
            _run_side_by_side(batch, preset, budget, sim, store, workers)
    results = []
    for grid in grids:
        for progress in grid.progresses():
            progress.stage("report")
        cells = [json.loads(read_document(_done_marker(grid.out, cell, seed))) for cell, seed in grid.jobs]
        results.append((grid.figure, cells))
    return results


def _plan(
    figure_name: str, preset: Preset, budget: AblationBudget, budget_name: str, seeds: int, sim: SimSpec, out: Path
) -> _Grid:
    """The figure's folder claimed for these settings, with its jobs and a fresh progress file."""
    figure = build_figure(figure_name, preset, budget)
    out.mkdir(parents=True, exist_ok=True)
    _claim(
        out / "grid.json",
        {
            "figure": figure.name,
            "preset": preset.name,
            "preset_hash": preset.content_hash,
            "budget": budget_name,
            "budget_settings": asdict(budget),
            "backend": sim.backend,
            **sim.rollout.named(),  # unset ones too: a rerun without them must not take a folder made with them
            "episodes": episode_starts.DRAW,
        },
        seeds,
    )
    jobs = [(cell, seed) for cell in figure.cells for seed in range(seeds)]
    return _Grid(figure, out, jobs, _Progress(out / "progress.json", len(jobs)))


def _run_folder_of(
    figure: Figure, cell: Cell, seed: int, base: Preset, budget: AblationBudget, sim: SimSpec, store: Path
) -> Path:
    """The store folder of the training run this cell and seed will use, known before its
    dataset is collected (the dataset's folder is named by its settings)."""
    preset = cell_preset(base, figure, cell, budget)
    dataset = None
    if cell.samples is not None:
        dataset = _dataset_folder(preset, cell.samples, budget.tiles, sim, store) / "data"
    return _run_folder(preset, dataset, budget.train_steps, seed, sim, store)


def _run_side_by_side(
    batch: list[tuple[_Grid, Cell, int]],
    preset: Preset,
    budget: AblationBudget,
    sim: SimSpec,
    store: Path,
    workers: int,
) -> None:
    """The cells on a pool of worker processes; the first failure cancels the cells not yet
    started and is raised (finished cells keep their results, so a rerun resumes)."""
    size = min(workers, len(batch))
    grids = {id(grid): grid for grid, _, _ in batch}.values()
    for grid in grids:
        pending = sum(1 for g, _, _ in batch if g is grid)
        for progress in grid.progresses():
            progress.parallel = size
        grid.progress.stage(f"{pending} cells, {size} at a time")
    overall = batch[0][0].overall  # shared by every grid of the run
    if overall:
        overall.stage(f"{len(batch)} cells of {len(grids)} figures, {size} at a time")
    # spawn, not fork: torch and MuJoCo hold threads a forked child would inherit dead
    context = multiprocessing.get_context("spawn")
    # Cells log warnings only (their evaluations are in their records, and lines from
    # parallel cells would not say whose they are), all of it under the command's -v.
    level = logging.DEBUG if project_level() <= logging.DEBUG else logging.WARNING
    logging_setup = {"initializer": configure_logging, "initargs": (level,)}
    with ProcessPoolExecutor(size, mp_context=context, **logging_setup) as pool:
        futures = {
            pool.submit(_cell_job, grid.figure.name, cell.name, seed, preset, budget, sim, grid.out, store): (
                grid,
                cell,
                seed,
            )
            for grid, cell, seed in batch
        }
        for future in as_completed(futures):
            grid, cell, seed = futures[future]
            try:
                result = future.result()
            except Exception as error:
                pool.shutdown(wait=False, cancel_futures=True)
                raise RuntimeError(f"ablate {grid.figure.name}: {cell.name} seed {seed} failed: {error}") from error
            _finished(grid, cell, seed, result)


def _finished(grid: _Grid, cell: Cell, seed: int, result: dict) -> None:
    for progress in grid.progresses():
        progress.finished(result["cell_wall_s"])
    logger.info("ablate %s: %s seed %d: final success %s", grid.figure.name, cell.name, seed, result["final_success"])


def _done_marker(out: Path, cell: Cell, seed: int) -> Path:
    return out / "cells" / cell.name / f"seed-{seed}" / "result.json"


def _cell_job(
    figure_name: str,
    cell_name: str,
    seed: int,
    preset: Preset,
    budget: AblationBudget,
    sim: SimSpec,
    out: Path,
    store: Path,
    progress: _Progress | None = None,
) -> dict:
    """One cell and seed, start to `result.json`; also what a worker process runs (with no
    progress file of its own: the parent counts finished cells)."""
    figure = build_figure(figure_name, preset, budget)
    cell = next(c for c in figure.cells if c.name == cell_name)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # MuJoCo's pool owns the cores, as in the CLI
    try:
        started = time.perf_counter()
        folder = _done_marker(out, cell, seed).parent
        result = _run_cell(figure, cell, seed, preset, budget, sim, folder, store, progress)
        result["cell_wall_s"] = round(time.perf_counter() - started, 1)
        write_atomic(folder / "result.json", json.dumps(result, indent=1) + "\n")
    finally:
        torch.set_num_threads(threads)
    return result


def cell_preset(base: Preset, figure: Figure, cell: Cell, budget: AblationBudget) -> Preset:
    """The base preset with the cell's overrides and the budget's evaluation cadence."""
    data = base.model_dump(mode="json")
    training = {
        **base.training,
        "eval_interval": budget.eval_interval,
        "eval_episodes": budget.eval_episodes,
        "checkpoint_interval": budget.eval_interval * EVALUATIONS_PER_CHECKPOINT,
        **cell.training,
    }
    name = f"{base.name}.{figure.name}.{cell.name}"[:80]
    contact_filter = cell.contact_filter.model_dump(mode="json") if cell.contact_filter else data["contact_filter"]
    return Preset(
        **{
            **data,
            "name": name,
            "weights": {**base.weights, **cell.weights},
            "planner": {**data["planner"], **cell.planner},
            "contact_filter": contact_filter,
            "training": training,
            "metadata": {**base.metadata, "ablation": {"figure": figure.name, "cell": cell.name}},
        }
    )


def _run_cell(
    figure: Figure,
    cell: Cell,
    seed: int,
    base: Preset,
    budget: AblationBudget,
    sim: SimSpec,
    folder: Path,
    store: Path,
    progress: _Progress | None,
) -> dict:
    preset = cell_preset(base, figure, cell, budget)
    stage = progress.stage if progress else (lambda text: None)
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / "preset.json", preset.model_dump_json(indent=2) + "\n")
    result = {
        "figure": figure.name,
        "cell": cell.name,
        "label": cell.label,
        "value": cell.value,
        "seed": seed,
        "backend": sim.backend,
        **sim.rollout.record(),
        "settings": {
            "samples": cell.samples,
            "tiles": budget.tiles if cell.samples else None,
            "weights": cell.weights,
            "planner": cell.planner,
            "contact_filter": cell.contact_filter.model_dump(mode="json") if cell.contact_filter else None,
            "training": cell.training,
            "train_steps": budget.train_steps,
            "num_envs": preset.training.get("num_envs"),
        },
        "preset": preset.name,
        "preset_hash": preset.content_hash,
        "dataset_id": None,
        "dataset": None,
    }
    dataset = None
    if cell.samples is not None:
        stage(f"collect for {cell.name}")
        dataset, summary = ensure_dataset(preset, cell.samples, budget.tiles, sim, store)
        result["dataset_id"], result["dataset"] = dataset.parent.name, summary
        if summary.get("stalled"):
            logger.warning("ablate %s: %s: the teacher stalled; the cell is not trained", figure.name, cell.name)
            return {**result, "trained": False, "curve": [], "final_success": None, **_time_statistics([])}
    stage(f"train {cell.name} seed {seed}")
    run, trained_here = ensure_run(preset, dataset, budget.train_steps, seed, sim, store)
    result.update(run_id=run.name, trained_by_this_cell=trained_here)
    result["curve"] = training_curve(run / "metrics.jsonl")
    stage(f"eval {cell.name} seed {seed}")
    evaluation = evaluate_blocks(run / "checkpoint.pt", budget.final_eval_episodes, sim, folder)
    result.update(trained=True, **evaluation)
    if cell.teacher:
        stage(f"teacher {cell.name} seed {seed}")
        result["teacher"] = teacher_blocks(preset, budget.final_eval_episodes, sim, seed, evaluation)
    return result


def dataset_id(preset: Preset, samples: int, tiles: int, sim: SimSpec) -> str:
    settings = {
        "task": preset.task,
        "task_config": preset.task_config,
        "weights": preset.full_weights(),
        "planner": preset.planner.model_dump(mode="json"),
        "samples": samples,
        "tiles": tiles,
        "seed": DATASET_SEED,
        "backend": sim.backend,
        # Only where set, so a dataset of the scene's own physics, or one kept whole, keeps
        # the id it always had.
        **sim.rollout.record(),
        **({"contact_filter": preset.contact_filter.model_dump(mode="json")} if preset.contact_filter else {}),
    }
    digest = _digest(settings)
    return f"{preset.task}-n{samples}-k{preset.planner.samples_per_tile}-{digest}"


def _dataset_folder(preset: Preset, samples: int, tiles: int, sim: SimSpec, store: Path) -> Path:
    return store / "datasets" / dataset_id(preset, samples, tiles, sim)


def ensure_dataset(preset: Preset, samples: int, tiles: int, sim: SimSpec, store: Path) -> tuple[Path, dict]:
    """The dataset of these settings, collected or resumed; with its teacher summary. A
    teacher that stalls (`TeacherStalled`) is recorded as the dataset's outcome, so a rerun
    does not try again."""
    folder = _dataset_folder(preset, samples, tiles, sim, store)
    done = folder / "done.json"
    with folder_lock(folder, wait=True):
        if not done.exists():
            _collect_dataset(preset, samples, tiles, sim, folder)
    return folder / "data", json.loads(read_document(done))


def _collect_dataset(preset: Preset, samples: int, tiles: int, sim: SimSpec, folder: Path) -> None:
    done = folder / "done.json"
    # The dataset's preset: what collection records and checks on resume (training
    # overrides do not change what is collected, so they stay the base's).
    data_preset = preset.model_copy(update={"name": f"{preset.task}.dataset", "training": {}})
    write_atomic(folder / "preset.json", data_preset.model_dump_json(indent=2) + "\n")
    shard = min(20_000, max(500, samples // 4))
    settings = CollectSettings(
        samples=samples, tiles=tiles, sim=sim, seed=DATASET_SEED, shard_samples=shard, progress=False
    )
    logger.info("ablate: collecting %s (%d samples, K=%d)", folder.name, samples, preset.planner.samples_per_tile)
    started = time.perf_counter()
    try:
        manifest = collect(data_preset, settings, folder / "data")
        summary = {"samples": manifest.samples, **manifest.statistics.summary()}
    except TeacherStalled as error:
        stored = load_manifest(folder / "data") if (folder / "data" / "manifest.json").exists() else None
        summary = {
            "samples": stored.samples if stored else 0,
            **(stored.statistics.summary() if stored else {}),
            "stalled": str(error),
        }
    summary["collect_wall_s"] = round(time.perf_counter() - started, 1)
    write_atomic(done, json.dumps(summary, indent=1) + "\n")


def run_key(preset: Preset, dataset: Path | None, steps: int, seed: int, sim: SimSpec) -> dict:
    """What makes a training run: the effective TD3 settings, not the preset's hash, so a
    cell that spells out a default (expert_fraction 0.5) shares the run of one that does not."""
    return {
        "task": preset.task,
        "task_config": preset.task_config,
        "td3": td3_config(preset).model_dump(mode="json"),
        "dataset": dataset.parent.name if dataset else None,
        "steps": steps,
        "seed": seed,
        "backend": sim.backend,
    }


def _run_folder(preset: Preset, dataset: Path | None, steps: int, seed: int, sim: SimSpec, store: Path) -> Path:
    return store / "runs" / f"s{seed}-{_digest(run_key(preset, dataset, steps, seed, sim))}"


def ensure_run(
    preset: Preset, dataset: Path | None, steps: int, seed: int, sim: SimSpec, store: Path
) -> tuple[Path, bool]:
    """The training run of these settings, trained or resumed from its checkpoint; and
    whether this call trained it (False: another cell of the store had)."""
    key = run_key(preset, dataset, steps, seed, sim)
    run = _run_folder(preset, dataset, steps, seed, sim, store)
    done = run / "done.json"
    with folder_lock(run, wait=True):
        if done.exists():
            return run, False
        started = time.perf_counter()
        training = TrainingRun(
            run, steps, dataset=dataset, backend=sim.backend, device=sim.device, seed=seed, progress=False
        )
        outcome = train_preset(preset, training)
        wall = round(time.perf_counter() - started, 1)
        write_atomic(done, json.dumps({**key, **outcome, "train_wall_s": wall}) + "\n")
    return run, True


def training_curve(metrics: Path) -> list[dict]:
    """One point per evaluation; a resumed run re-evaluates steps it had logged before its
    last checkpoint, and the later line wins."""
    points: dict[int, dict] = {}
    for record in read_records(metrics):
        points[record["env_steps"]] = {
            "env_steps": record["env_steps"],
            "transitions": record["transitions"],
            "success": record["success_rate"],
            "expert_fraction": record["expert_fraction"],
        }
    return [points[step] for step in sorted(points)]


def evaluate_blocks(checkpoint: Path, episodes: int, sim: SimSpec, folder: Path) -> dict:
    """`smpc2rl eval` of the trained policy, in blocks of at most 64 episodes (block b on
    seed EVAL_SEED + b), so the teacher can be run on the same initial states."""
    times: list[float] = []
    successes, crashes, episodes_out = 0.0, 0.0, []
    for block, size in enumerate(_blocks(episodes)):
        records = folder / f"eval_episodes_{block}.jsonl"
        result = evaluate_checkpoint(checkpoint, size, sim.backend, EVAL_SEED + block, records)
        times += result["policy_completion_times_s"]
        successes += result["policy_success_rate"] * size
        crashes += result["policy_crash_rate"] * size
        episodes_out += read_records(records)
    return {
        "eval_episodes": episodes,
        "final_success": round(successes / episodes, 4),
        "crash_rate": round(crashes / episodes, 4),
        **_time_statistics(times),
        "completion_times_s": times,
        "start_distances_m": [record["start_distance_m"] for record in episodes_out],
        "episode_success": [record["success"] for record in episodes_out],
        "episode_time_s": [record["time_s"] for record in episodes_out],
    }


def teacher_blocks(preset: Preset, episodes: int, sim: SimSpec, seed: int, evaluation: dict) -> dict:
    """The cell's teacher (its preset's planner and weights) on the evaluation's episodes,
    planner seed = training seed; `same_initial_states` compares the episodes' start
    distances with those the evaluation recorded, and `paired` times both on the episodes
    both solved (each side's own successes alone would favour the side that fails the
    hard episodes)."""
    times: list[float] = []
    successes, starts, solved, taken = 0.0, [], [], []
    for block, size in enumerate(_blocks(episodes)):
        result = teacher_on_episodes(preset, sim, size, EVAL_SEED + block, planner_seed=seed)
        times += result["completion_times_s"]
        successes += result["success_rate"] * size
        starts += result["start_distances_m"]
        solved += result["episode_success"]
        taken += result["episode_time_s"]
    same = len(starts) == len(evaluation["start_distances_m"]) and all(
        abs(a - b) < 1e-5 for a, b in zip(starts, evaluation["start_distances_m"], strict=True)
    )
    both = [i for i, won in enumerate(solved) if won and evaluation["episode_success"][i]]
    policy = _time_statistics([evaluation["episode_time_s"][i] for i in both])
    teacher = _time_statistics([taken[i] for i in both])
    return {
        "episodes": episodes,
        "success_rate": round(successes / episodes, 4),
        **_time_statistics(times),
        "completion_times_s": times,
        "same_initial_states": same,
        "paired": {
            "episodes_both_solved": len(both),
            "policy_time_mean_s": policy["completion_time_mean_s"],
            "policy_time_std_s": policy["completion_time_std_s"],
            "teacher_time_mean_s": teacher["completion_time_mean_s"],
            "teacher_time_std_s": teacher["completion_time_std_s"],
        },
    }


def _blocks(episodes: int) -> list[int]:
    full, rest = divmod(episodes, EVALUATION_WORLDS)
    return [EVALUATION_WORLDS] * full + ([rest] if rest else [])


def _time_statistics(times: list[float]) -> dict:
    return completion_times(times).rounded(4)


def _digest(settings: dict) -> str:
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:10]


def _claim(path: Path, key: dict, seeds: int) -> None:
    """A figure folder serves one grid: rerunning it with other settings would mix cells."""
    key = json.loads(json.dumps(key))  # tuples as the file holds them
    if path.exists():
        saved = json.loads(read_document(path))
        differs = [name for name, value in key.items() if saved.get(name) != value]
        if differs:
            raise ValueError(
                f"{path.parent} holds the grid of other settings ({', '.join(differs)} differ): "
                "choose another --out or rerun with the same settings"
            )
    write_atomic(path, json.dumps({**key, "seeds": seeds}, indent=1) + "\n")


class _Progress:
    """The grid's `progress.json` (`tasks.progress`): cells done of the total, the stage, eta_s."""

    def __init__(self, path: Path, total: int) -> None:
        self.path, self.total, self.done, self.walls = path, total, 0, []
        self.parallel = 1  # cells running at a time
        self.current = "starting"
        self._write()

    def stage(self, text: str) -> None:
        self.current = text
        self._write()

    def finished(self, wall_s: float | None) -> None:
        self.done += 1
        if wall_s is not None:
            self.walls.append(wall_s)
        self._write()

    def _write(self) -> None:
        left = self.total - self.done
        mean = sum(self.walls) / len(self.walls) if self.walls else None
        eta = mean * left / max(1, min(self.parallel, left)) if mean is not None else None
        write_progress(self.path, Progress(self.done, self.total, "cells", eta_s=eta, stage=self.current))
