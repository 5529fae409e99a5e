"""`smpc2rl ablate`: a tiny grid end to end, its report's numbers, resume, shared runs, Q1's episodes."""

from __future__ import annotations

import hashlib
import json
import re
import statistics
from pathlib import Path

import pytest

from workbench.cli.ablate import figure_names, figures_shown_by
from workbench.cli.main import build_parser
from workbench.experiments.ablation_budgets import AblationBudget
from workbench.experiments.ablations import run_figure, run_figures
from workbench.experiments.ablations.figures import ALL_FIGURES, FIGURES, build_figure
from workbench.experiments.ablations.grid import cell_preset, dataset_id, ensure_dataset, run_key
from workbench.experiments.ablations.teacher import evaluation_starts, start_distances
from workbench.experiments.ablations.verdicts import FAILS, HOLDS, NOT_MEASURED, CellSummary, verdicts
from workbench.pipeline.training import td3_config
from workbench.planning.sim_spec import CPU_SIM, SimSpec
from workbench.presets import Preset, load_preset

TINY = AblationBudget(
    samples=80,
    tiles=4,
    train_steps=16,
    eval_interval=8,
    eval_episodes=4,
    final_eval_episodes=4,
    dataset_sizes=(40, 80),
    samples_per_tile=(4, 8),
)


@pytest.fixture(scope="module")
def tiny_preset() -> Preset:
    """toy_push_cpu with a small planner and learner: the grid's plumbing, not its learning."""
    base = load_preset("presets/toy_push_cpu.json")
    data = base.model_dump(mode="json")
    training = {**base.training, "num_envs": 4, "batch_size": 32, "actor_hidden": [16], "critic_hidden": [16]}
    planner = {**data["planner"], "samples_per_tile": 8, "horizon_steps": 20}
    return Preset(**{**data, "name": "toy_tiny", "planner": planner, "training": training})


@pytest.fixture(scope="module")
def training_grid(tiny_preset: Preset, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ablate") / "training"
    run_figure("training", tiny_preset, TINY, "tiny", 1, CPU_SIM, out, command="test")
    return out


def _table(report: str) -> dict[str, list[str]]:
    rows = {}
    for line in report.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and len(cells) == 8 and not set(cells[0]) <= {"-"}:
            rows[cells[0]] = cells
    return rows


def _mean_std(text: str) -> tuple[float, float]:
    match = re.fullmatch(r"([0-9.]+) ± ([0-9.]+)", text)
    assert match, text
    return float(match[1]), float(match[2])


def test_every_figure_has_cells_and_a_cli_entry(tiny_preset: Preset) -> None:
    for name in FIGURES:
        assert build_figure(name, tiny_preset, TINY).cells
    args = build_parser().parse_args(["ablate", "q1-speed", "--preset", "p.json", "--budget", "small"])
    assert (args.figure, args.seeds, args.budget) == (["q1-speed"], 3, "small")
    assert figure_names([ALL_FIGURES]) == list(FIGURES)
    assert figure_names(["phase-out", "training"]) == ["training", "phase-out"]  # the paper's order
    for wrong, field in ((["all", "training"], "alone"), (["training", "training"], "twice")):
        with pytest.raises(ValueError, match=field):
            figure_names(wrong)
    reach = load_preset("presets/spot_reach_cpu.json")  # no contact-mode terms: `all` leaves q4 out
    assert figures_shown_by(reach, TINY, list(FIGURES)) == [name for name in FIGURES if name != "q4-multimodality"]


def test_multimodality_turns_the_tasks_mode_terms_off(tiny_preset: Preset) -> None:
    figure = build_figure("q4-multimodality", tiny_preset, TINY)
    single, multi, filtered = figure.cells
    assert single.weights == {} and multi.weights == {"pusher_behind_puck": 0.0}
    assert single.samples == multi.samples == filtered.samples
    # the remedy: the free teacher's data, kept only where it stays in the task's mode
    assert filtered.weights == multi.weights and filtered.contact_filter.modes == ("arm",)
    assert single.contact_filter is None and multi.contact_filter is None
    ids = {
        dataset_id(cell_preset(tiny_preset, figure, cell, TINY), TINY.samples, TINY.tiles, CPU_SIM)
        for cell in figure.cells
    }
    assert len(ids) == 3  # the filter keys a dataset of its own
    assert cell_preset(tiny_preset, figure, filtered, TINY).contact_filter == filtered.contact_filter


def _q4_cell(name: str, final: float, arm_share: float) -> CellSummary:
    none = [None, None]
    return CellSummary(
        name=name, label=name, value=name, seeds=2, final=[final, final], area=none, max_drop=none,
        time_mean=none, time_std=none, teacher_time_mean=none, teacher_time_std=none, teacher_success=[1.0, 1.0],
        dataset_mode_shares={"arm": arm_share, "legs": 1 - arm_share}, same_initial_states=[True, True], paired=[],
    )  # fmt: skip


def test_the_filter_is_judged_a_remedy_only_when_it_purifies_the_data_and_trains_better() -> None:
    single, multi = _q4_cell("single-mode", 0.9, 0.95), _q4_cell("multi-mode", 0.1, 0.5)
    two = verdicts("q4-multimodality", {"single-mode": single, "multi-mode": multi}, "arm")
    assert len(two) == 3  # a grid from before the remedy cell: the paper's three claims only
    for filtered, state in (
        (_q4_cell("multi-mode-filtered", 0.6, 0.9), HOLDS),
        (_q4_cell("multi-mode-filtered", 0.15, 0.9), FAILS),  # purer, but trains hardly better
        (_q4_cell("multi-mode-filtered", 0.6, 0.52), FAILS),  # trains better, but the filter kept the mix
    ):
        cells = {"single-mode": single, "multi-mode": multi, "multi-mode-filtered": filtered}
        remedy = verdicts("q4-multimodality", cells, "arm")[-1]
        assert "remedy" in remedy.claim and remedy.state == state
    # a budget where not even single-mode data learns tells the data apart in neither claim
    idle = {"single-mode": _q4_cell("single-mode", 0.0, 0.95), "multi-mode": multi}
    idle["multi-mode-filtered"] = _q4_cell("multi-mode-filtered", 0.6, 0.9)
    assert [v.state for v in verdicts("q4-multimodality", idle, "arm")[2:]] == [NOT_MEASURED, NOT_MEASURED]


def test_a_cell_that_spells_out_a_default_shares_the_defaults_run(tiny_preset: Preset) -> None:
    def key(figure_name: str, cell_name: str) -> dict:
        figure = build_figure(figure_name, tiny_preset, TINY)
        cell = next(c for c in figure.cells if c.name == cell_name)
        return run_key(cell_preset(tiny_preset, figure, cell, TINY), None, TINY.train_steps, 0, CPU_SIM)

    assert key("expert-fraction", "fraction-0.5") == key("training", "expert") == key("phase-out", "threshold-0.1")
    assert key("expert-fraction", "fraction-0.25") != key("training", "expert")


def test_a_sim_spec_without_rollout_options_keeps_the_stores_dataset_and_run_ids(tiny_preset: Preset) -> None:
    """A store finds its datasets and runs again by ids digested from these keys, which held
    the bare backend name: the scene's own physics must key them byte for byte as before."""
    old_dataset_key = {
        "task": tiny_preset.task,
        "task_config": tiny_preset.task_config,
        "weights": tiny_preset.full_weights(),
        "planner": tiny_preset.planner.model_dump(mode="json"),
        "samples": TINY.samples,
        "tiles": TINY.tiles,
        "seed": 0,
        "backend": "mujoco",
    }
    digest = hashlib.sha256(json.dumps(old_dataset_key, sort_keys=True, default=str).encode()).hexdigest()[:10]
    old_dataset_id = f"{tiny_preset.task}-n{TINY.samples}-k{tiny_preset.planner.samples_per_tile}-{digest}"
    assert dataset_id(tiny_preset, TINY.samples, TINY.tiles, CPU_SIM) == old_dataset_id
    old_run_key = {
        "task": tiny_preset.task,
        "task_config": tiny_preset.task_config,
        "td3": td3_config(tiny_preset).model_dump(mode="json"),
        "dataset": old_dataset_id,
        "steps": TINY.train_steps,
        "seed": 1,
        "backend": "mujoco",
    }
    dataset = Path("store") / "datasets" / old_dataset_id / "data"
    key = run_key(tiny_preset, dataset, TINY.train_steps, 1, CPU_SIM)
    assert json.dumps(key) == json.dumps(old_run_key)  # same order too: done.json holds the key as written
    assert run_key(tiny_preset, dataset, TINY.train_steps, 1, SimSpec("warp"))["backend"] == "warp"


def test_rollout_options_key_a_dataset_of_their_own(tiny_preset: Preset) -> None:
    coarse = SimSpec.of("mujoco", rollout_substeps=1)
    default = dataset_id(tiny_preset, TINY.samples, TINY.tiles, CPU_SIM)
    assert dataset_id(tiny_preset, TINY.samples, TINY.tiles, coarse) != default


def test_a_grid_writes_results_png_and_a_report_of_its_own_numbers(training_grid: Path) -> None:
    results = [json.loads(line) for line in (training_grid / "results.jsonl").read_text().splitlines()]
    assert [(r["cell"], r["seed"]) for r in results] == [("expert", 0), ("no-expert", 0)]
    assert (training_grid / "training.png").stat().st_size > 1000
    assert results[0]["dataset_id"] and results[1]["dataset_id"] is None
    assert results[1]["settings"]["training"] == {"expert_mixing": False}
    for result in results:
        assert [p["env_steps"] for p in result["curve"]] == [8, 16]
        preset = json.loads((training_grid / "cells" / result["cell"] / "seed-0" / "preset.json").read_text())
        assert preset["training"]["eval_interval"] == TINY.eval_interval
    report = (training_grid / "report.md").read_text()
    rows = _table(report)
    for result in results:
        final, spread = _mean_std(rows[result["label"]][5])
        assert final == pytest.approx(result["final_success"], abs=5e-4) and spread == 0.0
        area, _ = _mean_std(rows[result["label"]][6])
        assert area == pytest.approx(statistics.fmean(p["success"] for p in result["curve"]), abs=5e-4)
    verdicts = re.findall(r"^- \*\*(holds|does not hold|not measured)\*\*: ", report, flags=re.MULTILINE)
    assert len(verdicts) == 4
    progress = json.loads((training_grid / "progress.json").read_text())
    assert (progress["done"], progress["total"], progress["stage"]) == (2, 2, "report")


def test_a_rerun_skips_finished_cells_and_trains_nothing(training_grid: Path, tiny_preset: Preset) -> None:
    markers = sorted(training_grid.glob("cells/*/seed-*/result.json")) + sorted(training_grid.glob("runs/*/*.jsonl"))
    before = {path: path.stat().st_mtime_ns for path in markers}
    checkpoints = {path: path.stat().st_mtime_ns for path in training_grid.glob("runs/*/checkpoint.pt")}
    assert len(before) == 4 and len(checkpoints) == 2
    run_figure("training", tiny_preset, TINY, "tiny", 1, CPU_SIM, training_grid, command="test")
    assert {path: path.stat().st_mtime_ns for path in markers} == before
    assert {path: path.stat().st_mtime_ns for path in training_grid.glob("runs/*/checkpoint.pt")} == checkpoints


def test_cells_run_side_by_side_give_the_sequential_grids_results(
    training_grid: Path, tiny_preset: Preset, tmp_path: Path
) -> None:
    """Two worker processes start the expert cells of seeds 0 and 1 together: both need the
    one dataset, which the first collects under its lock while the second waits for it."""
    run_figure("training", tiny_preset, TINY, "tiny", 2, CPU_SIM, tmp_path, command="test", workers=2)
    keys = ("cell", "seed", "dataset_id", "run_id", "curve", "final_success", "completion_times_s")
    for name in ("expert", "no-expert"):
        alone = json.loads((training_grid / "cells" / name / "seed-0" / "result.json").read_text())
        side_by_side = json.loads((tmp_path / "cells" / name / "seed-0" / "result.json").read_text())
        assert {k: side_by_side[k] for k in keys} == {k: alone[k] for k in keys}
    (dataset,) = tmp_path.glob("datasets/*")
    shards = sorted(path.relative_to(dataset / "data").as_posix() for path in dataset.glob("data/shards/*"))
    manifest = json.loads((dataset / "data" / "manifest.json").read_text())
    assert shards == sorted(shard["file"] for shard in manifest["shards"])  # one collection, not two
    trained_here = [
        json.loads((tmp_path / "cells" / "expert" / f"seed-{s}" / "result.json").read_text())["trained_by_this_cell"]
        for s in (0, 1)
    ]
    assert trained_here == [True, True]


def test_a_folder_refuses_another_grids_settings(training_grid: Path, tiny_preset: Preset) -> None:
    other = AblationBudget(**{**TINY.__dict__, "train_steps": 32})
    with pytest.raises(ValueError, match="budget_settings"):
        run_figure("training", tiny_preset, other, "tiny", 1, CPU_SIM, training_grid)


def test_cells_with_the_same_settings_share_their_dataset(tiny_preset: Preset, training_grid: Path) -> None:
    folder = training_grid / "datasets" / dataset_id(tiny_preset, TINY.samples, TINY.tiles, CPU_SIM)
    stamp = (folder / "done.json").stat().st_mtime_ns
    data, summary = ensure_dataset(tiny_preset, TINY.samples, TINY.tiles, CPU_SIM, training_grid)
    assert data == folder / "data" and summary["samples"] >= TINY.samples
    assert (folder / "done.json").stat().st_mtime_ns == stamp


def test_q1_times_teacher_and_policy_on_the_same_episodes(tiny_preset: Preset, training_grid: Path) -> None:
    """The q1 cell is the training figure's expert cell: through a shared store it trains
    nothing new and runs the teacher from the evaluation's initial states."""
    out = training_grid.parent / "q1"
    run_figure("q1-speed", tiny_preset, TINY, "tiny", 1, CPU_SIM, out, store=training_grid, command="test")
    (result,) = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert result["trained_by_this_cell"] is False
    assert result["teacher"]["same_initial_states"] is True
    assert result["teacher"]["episodes"] == TINY.final_eval_episodes
    paired = result["teacher"]["paired"]
    assert 0 <= paired["episodes_both_solved"] <= TINY.final_eval_episodes
    starts = start_distances(evaluation_starts(tiny_preset, TINY.final_eval_episodes, 100))
    recorded = [
        json.loads(line)["start_distance_m"]
        for line in (out / "cells/policy-vs-teacher/seed-0/eval_episodes_0.jsonl").read_text().splitlines()
    ]
    assert recorded == pytest.approx(starts, abs=1e-6)
    assert "Policy and teacher were timed on the same episodes. Rule:" in (out / "report.md").read_text()


def test_figures_run_together_share_one_store_and_count_every_cell(
    tiny_preset: Preset, training_grid: Path, tmp_path: Path
) -> None:
    """Two figures in one run: q1's cell reuses the training figure's expert run, so it is
    scheduled after the runs are trained and trains nothing; each figure gets its report,
    the same numbers as when run alone, and `progress.json` counts the cells of both."""
    found = run_figures(["training", "q1-speed"], tiny_preset, TINY, "tiny", 1, CPU_SIM, tmp_path)
    assert set(found) == {"training", "q1-speed"} and all(found.values())
    assert sorted(path.name for path in (tmp_path / "store" / "runs").iterdir()) == sorted(
        path.name for path in (training_grid / "runs").iterdir()
    )
    for figure in ("training", "q1-speed"):
        assert (tmp_path / figure / "report.md").exists() and (tmp_path / figure / f"{figure}.png").exists()
    (q1,) = [json.loads(line) for line in (tmp_path / "q1-speed" / "results.jsonl").read_text().splitlines()]
    assert q1["trained_by_this_cell"] is False
    alone = json.loads((training_grid / "cells" / "expert" / "seed-0" / "result.json").read_text())
    together = json.loads((tmp_path / "training" / "cells" / "expert" / "seed-0" / "result.json").read_text())
    assert (together["run_id"], together["curve"]) == (alone["run_id"], alone["curve"])
    assert q1["run_id"] == together["run_id"]
    progress = json.loads((tmp_path / "progress.json").read_text())
    assert (progress["done"], progress["total"], progress["stage"]) == (3, 3, "report")


def test_a_preset_that_needs_recovery_data_is_refused_before_any_cell_runs(tmp_path: Path) -> None:
    preset = load_preset("presets/spot_box_push_cpu_recovery.json")
    with pytest.raises(ValueError, match="recovery_fraction needs a recovery dataset"):
        run_figure("training", preset, TINY, "tiny", 1, CPU_SIM, tmp_path / "grid", command="test")
    assert not (tmp_path / "grid").exists()
