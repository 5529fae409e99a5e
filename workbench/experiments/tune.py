"""Weight search (`smpc2rl tune`): cost weights that solve the task in its intended contact mode.

The search space is the preset's cost model itself: every weight between its pydantic
bounds (and, if asked, a few planner settings). Each candidate is scored by running the
same batch of randomised episodes side by side through `PlanningLoop` (one tile per
episode, the same seed every trial, so every candidate faces the same starts, objects
and goals): success rate, completion time mean and spread, and the share of contact
steps in the task's `intended_mode`. An objective (lexicographic by default) turns the
scores into one number for the sampler, Optuna's TPE.

Every finished trial is appended to `<out>/trials.jsonl` as one line; a rerun re-tells
Optuna the finished trials and goes on. The sampler is reseeded from (seed, trial
number) before each trial, so trial n depends only on the seed and the trials before
it: an interrupted and resumed search proposes what an uninterrupted one would, and on
the CPU backend (deterministic episodes) the same seed gives the same trials.

How a weight is searched: with a lower bound > 0, log-uniform between its bounds; with
a lower bound of 0, log-uniform over [high * 10^-3.5, high] with the lowest half-decade
(below high * 1e-3) meaning exactly 0, so a term can be switched off (about 1/7 of the
prior mass) and otherwise spans three decades below its upper bound.
"""

from __future__ import annotations

import io
import json
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from costs.registry import COST_MODELS, cost_model
from tasks.base import ContactMode
from tasks.files import read_document, write_atomic, write_bytes_atomic
from tasks.locks import folder_lock
from tasks.records import append_record, read_records
from tasks.registry import make_task
from workbench.migration import planner_in_todays_form
from workbench.planning.seeds import SEED_STRIDE
from workbench.planning.sim_spec import Integrator, SimSpec
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset, save_preset

TRIALS_FILE = "trials.jsonl"
SEARCH_FILE = "search.json"
RESULT_FILE = "result.json"
SCATTER_FILE = "scatter.png"
ZERO_DECADES = 3.0  # a weight with lower bound 0 spans this many decades below its upper bound ...
OFF_DECADES = 0.5  # ... and this further half-decade below them means 0 (the term off)


class TuneError(ValueError):
    """Bad search settings or an output folder that holds a different search."""


# --- the search space ---------------------------------------------------------------------
@dataclass(frozen=True)
class Dimension:
    """One searched setting: `weights.<term>` or `planner.<field>`, and how it is sampled.

    The sampler sees `x`; `value(x)` is what the planner gets. Where `zero_below` is set,
    x below it means 0."""

    name: str
    low: float
    high: float
    log: bool
    integer: bool = False
    zero_below: float | None = None

    def distribution(self):
        import optuna

        if self.integer:
            return optuna.distributions.IntDistribution(int(self.low), int(self.high), log=self.log)
        return optuna.distributions.FloatDistribution(self.low, self.high, log=self.log)

    def value(self, x: float) -> float | int:
        if self.integer:
            return int(x)
        if self.zero_below is not None and x < self.zero_below:
            return 0.0
        return float(min(max(x, self.low), self.high))

    def encode(self, value: float) -> float | int:
        """The x whose value is `value` (or the nearest one: a weight in (0, zero_below) is
        not representable and becomes zero_below)."""
        if self.integer:
            return int(min(max(value, self.low), self.high))
        if self.zero_below is not None and value < self.zero_below:
            return self.low if value <= 0 else self.zero_below
        return float(min(max(value, self.low), self.high))


def weight_dimensions(task: str) -> list[Dimension]:
    dimensions = []
    for term, (low, high, _) in COST_MODELS[task].bounds().items():
        if low > 0:
            dimensions.append(Dimension(f"weights.{term}", low, high, log=True))
        elif low == 0 and high > 0:
            floor = high * 10 ** -(ZERO_DECADES + OFF_DECADES)
            dimensions.append(Dimension(f"weights.{term}", floor, high, log=True, zero_below=high * 10**-ZERO_DECADES))
        else:  # a signed weight: no log scale makes sense
            dimensions.append(Dimension(f"weights.{term}", low, high, log=False))
    return dimensions


def planner_dimensions(base: PlannerConfig) -> list[Dimension]:
    """The planner settings worth searching beside the weights: the noise range and the
    horizon (K, the budget, stays the preset's). sigma_min is searched as a fraction of
    sigma_max, so every candidate has sigma_min <= sigma_max; the horizon spans from the
    knots/executed steps it must cover to twice the preset's."""
    shortest = max(base.control_points, base.execution_steps, 2)
    longest = min(1000, max(shortest + 1, 2 * base.horizon_steps))
    return [
        Dimension("planner.sigma_max", 0.05, 2.0, log=True),
        Dimension("planner.sigma_min_fraction", 0.0, 1.0, log=False),
        Dimension("planner.horizon_steps", shortest, longest, log=False, integer=True),
    ]


def candidate(dimensions: list[Dimension], params: dict[str, Any], base: PlannerConfig) -> tuple[dict, PlannerConfig]:
    """The weights and planner config of one point of the space."""
    weights, planner = {}, base.model_dump()
    for dimension in dimensions:
        kind, name = dimension.name.split(".", 1)
        value = dimension.value(params[dimension.name])
        if kind == "weights":
            weights[name] = value
        else:
            planner[name] = value
    if "sigma_min_fraction" in planner:
        planner["sigma_min"] = planner.pop("sigma_min_fraction") * planner["sigma_max"]
    return weights, PlannerConfig(**planner)


def start_params(dimensions: list[Dimension], weights: dict[str, float], base: PlannerConfig) -> dict[str, Any]:
    """The point of the space that is the preset itself (its weights and planner)."""
    planner = base.model_dump()
    planner["sigma_min_fraction"] = planner["sigma_min"] / planner["sigma_max"] if planner["sigma_max"] else 0.0
    params = {}
    for dimension in dimensions:
        kind, name = dimension.name.split(".", 1)
        params[dimension.name] = dimension.encode((weights if kind == "weights" else planner)[name])
    return params


# --- the objective ------------------------------------------------------------------------
METRICS = {
    # name: (what it is, in the result's statement; how good in [0, 1] a summary is)
    "success": "maximise the success rate",
    "intended": "maximise the intended-mode share of contact steps",
    "time": "minimise the completion time mean",
    "time_std": "minimise the completion time spread",
}


class Objective(BaseModel):
    """Ordered metrics (lexicographic) or metric weights (a weighted sum), each metric
    scored in [0, 1] where 1 is best: success rate; intended-mode share; 1 - time mean /
    time limit (0 with no success); 1 - time std / time limit."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    metrics: tuple[str, ...]
    weights: tuple[float, ...] | None = None  # None: lexicographic

    @classmethod
    def parse(cls, text: str) -> Objective:
        """`success,intended,time` (lexicographic, first most important) or
        `success=1,time=0.2` (weighted sum)."""
        parts = [part.strip() for part in text.split(",") if part.strip()]
        if not parts:
            raise TuneError("objective: give at least one of " + ", ".join(METRICS))
        weighted = ["=" in part for part in parts]
        if any(weighted) and not all(weighted):
            raise TuneError(f"objective {text!r}: either order metrics (a,b,c) or weigh them all (a=1,b=0.5)")
        names, weights = [], []
        for part in parts:
            name, _, weight = part.partition("=")
            if name not in METRICS:
                raise TuneError(f"objective: {name!r} is not one of {', '.join(METRICS)}")
            if name in names:
                raise TuneError(f"objective: {name!r} appears twice")
            names.append(name)
            if weight:
                try:
                    weights.append(float(weight))
                except ValueError:
                    raise TuneError(f"objective: weight {weight!r} of {name} is not a number") from None
        return cls(metrics=tuple(names), weights=tuple(weights) if all(weighted) else None)

    def statement(self, intended: ContactMode | None, episodes: int) -> str:
        def said(name: str) -> str:
            words = METRICS[name]
            return words.replace("intended-mode", f"intended-mode ({intended.name.lower()})") if intended else words

        if self.weights is None:
            order = ", then ".join(said(name) for name in self.metrics)
            return f"{order} (lexicographic, each term resolved to 1/{episodes + 1} of the one before)"
        terms = " + ".join(f"{w:g} x [{said(name)}]" for name, w in zip(self.metrics, self.weights, strict=True))
        return f"maximise {terms} (each metric scored in [0, 1], 1 best)"

    def goodness(self, scores: dict[str, Any], time_limit_s: float) -> dict[str, float]:
        time_mean = scores["completion_time_mean_s"]
        return {
            "success": scores["success_rate"],
            "intended": scores["intended_mode_share"] or 0.0,
            "time": 1.0 - time_mean / time_limit_s if time_mean is not None else 0.0,
            "time_std": 1.0 - scores["completion_time_std_s"] / time_limit_s if time_mean is not None else 0.0,
        }

    def value(self, scores: dict[str, Any], time_limit_s: float, episodes: int) -> float:
        good = self.goodness(scores, time_limit_s)
        if self.weights is not None:
            return sum(w * good[name] for name, w in zip(self.metrics, self.weights, strict=True))
        # success takes steps of 1/episodes; each next term is scaled below the last's step
        step = 1.0 / (episodes + 1)
        return sum(good[name] * step**rank for rank, name in enumerate(self.metrics))


# --- settings and records -----------------------------------------------------------------
class SearchSettings(BaseModel):
    """What defines a search: kept in `<out>/search.json` (a rerun must match it) and in the
    frozen preset's metadata."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    preset: str
    preset_hash: str
    task: str
    backend: str
    episodes: int = Field(ge=1, description="episodes per trial, run side by side")
    seed: int
    objective: Objective
    objective_statement: str
    planner: PlannerConfig
    search_planner: bool
    start_from_preset: bool
    startup_trials: int = Field(ge=0)
    sampler: str
    dimensions: list[dict[str, Any]]
    rollout: dict[str, int | str] = Field(
        default_factory=dict, description="the sample worlds' physics where not the scene's (RolloutOptions.record)"
    )


def read_trials(path: Path) -> list[dict]:
    """The finished trials; a torn last line (a crash mid-append) is dropped from the file."""
    return read_records(path, repair=True)


def best_trial(records: list[dict]) -> dict | None:
    """The highest objective; the earliest of equals."""
    return max(records, key=lambda record: (record["objective"], -record["number"])) if records else None


# --- scoring one candidate ----------------------------------------------------------------
def evaluate(
    preset: Preset,
    weights: dict[str, float],
    planner: PlannerConfig,
    episodes: int,
    seed: int,
    sim: SimSpec,
) -> dict[str, Any]:
    """Run `episodes` episodes side by side (one tile each) with these weights; the plant's
    seed fixes every episode's start, object and goal, so candidates face the same batch."""
    from workbench.planning.loop import PlanningLoop

    task = make_task(preset.task, preset.task_config)
    loop = PlanningLoop(task, cost_model(preset.task, weights), planner, sim, episodes, seed)
    stats = loop.run(episodes, progress=False)
    summary = stats.summary()
    contact_steps = sum(stats.mode_counts[1:])
    intended = task.intended_mode
    share = stats.mode_counts[intended] / contact_steps if intended is not None and contact_steps else None
    if intended is not None and share is None:
        share = 0.0  # never touched the object: no step in the intended mode
    return {
        "success_rate": summary["success_rate"],
        "completion_time_mean_s": summary["completion_time_mean_s"],
        "completion_time_std_s": summary["completion_time_std_s"],
        "intended_mode_share": None if share is None else round(share, 4),
        "contact_mode_shares": summary["contact_mode_shares"],
        "contact_steps": contact_steps,
        "crashes": summary["crashes"],
        "diverged": summary["diverged"],
        "episodes": summary["episodes"],
    }


# --- the search ---------------------------------------------------------------------------
@dataclass(frozen=True)
class SearchRequest:
    preset: Preset
    out: Path
    trials: int
    episodes: int
    seed: int = 0
    objective: str = "success,intended,time"
    backend: str = "mujoco"
    planner: PlannerConfig | None = None  # the preset's with CLI overrides (K); None: the preset's
    search_planner: bool = False
    start_from_preset: bool = True
    startup_trials: int = 10
    max_wall_s: float | None = None
    rollout_substeps: int | None = None
    rollout_integrator: Integrator | None = None
    compile_step: bool = False  # how the sample worlds' step runs, not what it computes: not in search.json

    def sim(self) -> SimSpec:
        """Where every candidate plans: the backend, the sample worlds' physics and step."""
        return SimSpec.of(
            self.backend,
            rollout_substeps=self.rollout_substeps,
            rollout_integrator=self.rollout_integrator,
            compile_step=self.compile_step,
        )


def search_settings(request: SearchRequest) -> SearchSettings:
    import optuna

    preset = request.preset
    task = make_task(preset.task, preset.task_config)
    objective = Objective.parse(request.objective)
    if "intended" in objective.metrics and task.intended_mode is None:
        raise TuneError(f"objective: {preset.task} names no intended contact mode; leave 'intended' out")
    planner = request.planner or preset.planner
    return SearchSettings(
        preset=preset.name,
        preset_hash=preset.content_hash,
        task=preset.task,
        backend=request.backend,
        episodes=request.episodes,
        seed=request.seed,
        objective=objective,
        objective_statement=objective.statement(task.intended_mode, request.episodes),
        planner=planner,
        search_planner=request.search_planner,
        start_from_preset=request.start_from_preset,
        startup_trials=request.startup_trials,
        sampler=f"optuna {optuna.__version__} TPESampler(multivariate), reseeded per trial from (seed, trial number)",
        dimensions=[vars(d) for d in _dimensions(preset.task, planner, request.search_planner)],
        rollout=request.sim().rollout.record(),
    )


def _dimensions(task: str, planner: PlannerConfig, search_planner: bool) -> list[Dimension]:
    return weight_dimensions(task) + (planner_dimensions(planner) if search_planner else [])


def _check_same_search(folder: Path, settings: SearchSettings) -> None:
    path = folder / SEARCH_FILE
    if not path.exists():
        write_atomic(path, settings.model_dump_json(indent=1) + "\n")
        return
    stored = json.loads(read_document(path))
    if isinstance(stored.get("planner"), dict):  # in today's form (a search stored with a flat optimizer)
        planner = planner_in_todays_form(stored["planner"], str(path))
        stored["planner"] = json.loads(PlannerConfig(**planner).model_dump_json())
    fresh = json.loads(settings.model_dump_json())
    stored.pop("sampler", None), fresh.pop("sampler", None)  # an optuna upgrade keeps the folder usable
    stored.setdefault("rollout", {})  # stored before rollout options were recorded: the scene's physics
    differing = [key for key in fresh if stored.get(key) != fresh[key]]
    if differing:
        details = "; ".join(f"{key}: {stored.get(key)!r} there, {fresh[key]!r} asked" for key in differing)
        raise TuneError(f"{folder} holds a different search ({details}); give another --out")


def _sampler(settings: SearchSettings, number: int):
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(
            seed=(settings.seed * SEED_STRIDE + number) % 2**32,
            multivariate=True,
            n_startup_trials=settings.startup_trials,
        )


def run_search(request: SearchRequest, log=print) -> dict[str, Any]:
    """Run (or continue) the search in `request.out` up to `request.trials` trials; returns
    the result (also written to `<out>/result.json`), with the best trial frozen."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    settings = search_settings(request)
    request.out.mkdir(parents=True, exist_ok=True)
    with folder_lock(request.out):  # one search per folder: a second would append the same trial numbers
        _check_same_search(request.out, settings)
        return _search(request, settings, log)


def _search(request: SearchRequest, settings: SearchSettings, log) -> dict[str, Any]:
    import optuna

    dimensions = _dimensions(settings.task, settings.planner, settings.search_planner)
    distributions = {d.name: d.distribution() for d in dimensions}
    time_limit_s = make_task(settings.task, request.preset.task_config).config.time_limit_s
    trials_path = request.out / TRIALS_FILE
    records = read_trials(trials_path)
    study = optuna.create_study(direction="maximize", sampler=_sampler(settings, 0))
    for record in records:  # re-tell the finished trials
        study.add_trial(
            optuna.trial.create_trial(params=record["params"], distributions=distributions, value=record["objective"])
        )
    if records:
        log(f"resuming: {len(records)} trial(s) in {trials_path}")
    sim = request.sim()  # every candidate plans alike
    started = time.perf_counter()
    while len(records) < request.trials:
        if request.max_wall_s is not None and time.perf_counter() - started > request.max_wall_s:
            log(f"stopped after {time.perf_counter() - started:.0f} s (--max-wall-s); rerun to continue")
            break
        number = len(records)
        study.sampler = _sampler(settings, number)
        source = "tpe"
        if number == 0 and settings.start_from_preset:
            study.enqueue_trial(start_params(dimensions, request.preset.full_weights(), settings.planner))
            source = "preset"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            trial = study.ask(distributions)
        params = dict(trial.params)
        weights, planner = candidate(dimensions, params, settings.planner)
        began = time.perf_counter()
        scores = evaluate(
            request.preset,
            weights,
            planner,
            settings.episodes,
            settings.seed,
            sim,
        )
        value = settings.objective.value(scores, time_limit_s, settings.episodes)
        study.tell(trial, value)
        record = {
            "number": number,
            "source": source,
            "params": params,
            "weights": weights,
            "planner": {k: v for k, v in planner.model_dump().items() if v != settings.planner.model_dump()[k]},
            "scores": scores,
            "objective": value,
            "wall_s": round(time.perf_counter() - began, 3),
        }
        append_record(trials_path, record, sync=True)
        records.append(record)
        best = best_trial(records)
        log(
            f"trial {number}: success {scores['success_rate']:.0%}, "
            f"intended {_percent(scores['intended_mode_share'])}, time {scores['completion_time_mean_s']} s, "
            f"objective {value:.4f} ({record['wall_s']:.1f} s); best so far: trial {best['number']}"
        )
    return finish(request, settings, records)


def _percent(share: float | None) -> str:
    return "n/a" if share is None else f"{share:.0%}"


def freeze_trial(preset: Preset, record: dict, settings: SearchSettings, trials: int) -> Preset:
    """The trial as a preset named `<preset>_tuned-<hash8>`, its scores and the search's
    settings in the metadata."""
    planner = PlannerConfig(**{**settings.planner.model_dump(), **record["planner"]})
    metadata = {
        "tune": {
            "trial": record["number"],
            "trials": trials,
            "scores": record["scores"],
            "objective": record["objective"],
            "search": json.loads(settings.model_dump_json()),
        }
    }
    base = f"{preset.name[:60]}_tuned"
    draft = Preset(
        name=base,
        task=preset.task,
        task_config=preset.task_config,
        weights=record["weights"],
        planner=planner,
        training=preset.training,
        thresholds=preset.thresholds,
        metadata=metadata,
    )
    return Preset(**{**draft.model_dump(), "name": f"{base}-{draft.content_hash[:8]}"})


def finish(request: SearchRequest, settings: SearchSettings, records: list[dict]) -> dict[str, Any]:
    best = best_trial(records)
    result: dict[str, Any] = {
        "out": str(request.out),
        "trials": len(records),
        "objective": settings.objective_statement,
        "wall_s": round(sum(record["wall_s"] for record in records), 1),
    }
    if best is not None:
        frozen = freeze_trial(request.preset, best, settings, len(records))
        path = save_preset(frozen, request.out)
        result.update(best_trial=best["number"], scores=best["scores"], weights=best["weights"], preset=str(path))
        if best["planner"]:
            result["planner"] = best["planner"]
    task = make_task(settings.task, request.preset.task_config)
    mode = task.intended_mode.name.lower() if task.intended_mode is not None else "intended mode"
    png = scatter_png(records, task.config.time_limit_s, mode) if records else None
    if png is not None:
        write_bytes_atomic(request.out / SCATTER_FILE, png)
        result["scatter"] = str(request.out / SCATTER_FILE)
    write_atomic(request.out / RESULT_FILE, json.dumps(result, indent=1) + "\n")
    return result


def trial_points(records: list[dict], time_limit_s: float) -> tuple[list[int], list[float], list[float], list[float]]:
    """(numbers, completion time mean, success rate, intended share) per trial; a trial
    without a success sits at the time limit, one without contact at share 0."""
    numbers = [r["number"] for r in records]
    times = [r["scores"]["completion_time_mean_s"] or time_limit_s for r in records]
    success = [r["scores"]["success_rate"] for r in records]
    share = [r["scores"]["intended_mode_share"] or 0.0 for r in records]
    return numbers, times, success, share


def scatter_png(records: list[dict], time_limit_s: float, mode: str) -> bytes | None:
    """Success against completion time, coloured by intended-mode share, the best starred
    (matplotlib, the `report` extra, off-screen); None without matplotlib."""
    try:
        import matplotlib
    except ImportError:
        return None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    numbers, times, success, share = trial_points(records, time_limit_s)
    figure, axis = plt.subplots(figsize=(4.6, 3.2), dpi=100)
    try:
        points = axis.scatter(times, success, c=share, cmap="viridis", vmin=0, vmax=1, s=28, edgecolors="k", lw=0.4)
        best = best_trial(records)
        if best is not None:
            index = numbers.index(best["number"])
            axis.scatter([times[index]], [success[index]], marker="*", s=220, c="red", zorder=3, label="best")
            axis.legend(loc="upper right")
        figure.colorbar(points, ax=axis, label=f"{mode} share of contact steps")
        axis.set_xlim(0, time_limit_s * 1.05)
        axis.set_ylim(-0.05, 1.05)
        axis.set_xlabel("completion time mean (s; at the limit: no success)")
        axis.set_ylabel("success rate")
        axis.set_title(f"{len(records)} trials")
        axis.grid(alpha=0.3)
        figure.tight_layout()
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png")
    finally:
        plt.close(figure)
    return buffer.getvalue()


def trials_reaching(records: list[dict], success: float, intended: float) -> dict[str, Any] | None:
    """The first trial with success >= `success` and intended share >= `intended`, with the
    trials and the evaluation seconds spent up to it (a benchmark's measure)."""
    spent = 0.0
    for count, record in enumerate(records, start=1):
        spent += record["wall_s"]
        share = record["scores"]["intended_mode_share"]
        if record["scores"]["success_rate"] >= success and (share or 0.0) >= intended:
            return {"trial": record["number"], "trials": count, "wall_s": round(spent, 1)}
    return None
