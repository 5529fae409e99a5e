"""Weight search: a tiny toy_push search end to end, resumed, bounded, reproducible, frozen."""

from __future__ import annotations

import json
import os
import re
from dataclasses import asdict
from pathlib import Path

import pytest

from costs.registry import COST_MODELS
from tasks.locks import FolderInUse, folder_lock
from workbench.cli.main import main
from workbench.experiments.tune import (
    TRIALS_FILE,
    Objective,
    SearchRequest,
    TuneError,
    candidate,
    planner_dimensions,
    read_trials,
    run_search,
    start_params,
    weight_dimensions,
)
from workbench.pipeline.jobs import Job, JobManager
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset, load_preset
from workbench.ui.tune_panel import scatter_image, trial_label, trials_view

pytest.importorskip("optuna")

TINY = PlannerConfig(samples_per_tile=8, horizon_steps=10, control_points=3, execution_steps=5)
PRESET = Preset(name="toy_tiny", task="toy_push", task_config={"time_limit_s": 0.6}, planner=TINY)


def _request(out: Path, trials: int, **overrides) -> SearchRequest:
    settings = {"episodes": 3, "seed": 5, "startup_trials": 2, **overrides}
    return SearchRequest(preset=PRESET, out=out, trials=trials, **settings)


def _trials(out: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in read_trials(out / TRIALS_FILE)]


@pytest.fixture(scope="module")
def full_search(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("full")
    return out, run_search(_request(out, 5), log=lambda _: None)


def test_a_search_writes_one_line_per_trial_and_starts_from_the_preset(full_search) -> None:
    out, result = full_search
    records = read_trials(out / TRIALS_FILE)
    assert [r["number"] for r in records] == list(range(5))
    assert records[0]["source"] == "preset" and records[0]["weights"] == PRESET.full_weights()
    assert result["trials"] == 5 and "lexicographic" in result["objective"]
    scores = records[0]["scores"]
    assert set(scores) >= {"success_rate", "completion_time_mean_s", "completion_time_std_s", "intended_mode_share"}


def test_every_candidate_lies_within_the_weight_bounds(full_search) -> None:
    bounds = COST_MODELS["toy_push"].bounds()
    for record in read_trials(full_search[0] / TRIALS_FILE):
        for term, value in record["weights"].items():
            low, high, _ = bounds[term]
            assert low <= value <= high, (record["number"], term, value)


def test_a_resumed_search_repeats_no_trial_and_matches_an_uninterrupted_one(tmp_path: Path, full_search) -> None:
    run_search(_request(tmp_path, 2), log=lambda _: None)
    assert len(read_trials(tmp_path / TRIALS_FILE)) == 2
    lines = []
    run_search(_request(tmp_path, 5), log=lines.append)
    assert lines[0].startswith("resuming: 2 trial(s)")
    assert [r["number"] for r in read_trials(tmp_path / TRIALS_FILE)] == list(range(5))
    # the same seed gives the same trials (CPU backend), interrupted or not
    assert _trials(tmp_path) == _trials(full_search[0])


def test_the_best_trial_is_frozen_as_a_preset_that_loads_with_its_scores(full_search) -> None:
    _, result = full_search
    preset = load_preset(result["preset"])
    assert preset.name.startswith("toy_tiny_tuned-") and preset.content_hash[:8] in preset.name
    assert preset.full_weights() == result["weights"]
    tune = preset.metadata["tune"]
    assert tune["trial"] == result["best_trial"] and tune["scores"] == result["scores"]
    assert tune["search"]["seed"] == 5 and tune["search"]["objective_statement"] == result["objective"]


def test_a_folder_holding_another_search_is_refused(tmp_path: Path) -> None:
    run_search(_request(tmp_path, 1), log=lambda _: None)
    with pytest.raises(TuneError, match="seed"):
        run_search(_request(tmp_path, 2, seed=6), log=lambda _: None)


def test_the_sample_worlds_physics_is_part_of_a_search(tmp_path: Path) -> None:
    run_search(_request(tmp_path, 1), log=lambda _: None)
    with pytest.raises(TuneError, match=re.escape("rollout: {} there, {'rollout_integrator': 'rk4'} asked")):
        run_search(_request(tmp_path, 2, rollout_integrator="rk4"), log=lambda _: None)
    path = tmp_path / "search.json"
    stored = json.loads(path.read_text())
    del stored["rollout"]  # stored before the sample worlds' physics was recorded
    path.write_text(json.dumps(stored))
    run_search(_request(tmp_path, 2), log=lambda _: None)
    assert [r["number"] for r in read_trials(tmp_path / TRIALS_FILE)] == [0, 1]


def test_a_search_stored_with_the_old_flat_optimizer_resumes(tmp_path: Path) -> None:
    run_search(_request(tmp_path, 1), log=lambda _: None)
    path = tmp_path / "search.json"
    stored = json.loads(path.read_text())
    del stored["planner"]["optimizer"]
    stored["planner"].update({"optimizer": "ps", "cem_elite_fraction": 0.1, "mppi_temperature": 0.1})
    path.write_text(json.dumps(stored))
    run_search(_request(tmp_path, 2), log=lambda _: None)
    assert [r["number"] for r in read_trials(tmp_path / TRIALS_FILE)] == [0, 1]


def test_zero_lower_bounds_are_searched_in_log_space_with_an_off_band() -> None:
    effort = next(d for d in weight_dimensions("toy_push") if d.name == "weights.effort")
    assert effort.log and effort.high == 2.0 and effort.low == pytest.approx(2.0 * 10**-3.5)
    assert effort.value(effort.low) == 0.0 and effort.value(0.01) == 0.01
    assert effort.value(effort.encode(0.0)) == 0.0


def test_objectives_parse_into_lexicographic_or_weighted_and_refuse_unknown_metrics() -> None:
    assert Objective.parse("success,intended,time").weights is None
    assert Objective.parse("success=1,time=0.5").weights == (1.0, 0.5)
    with pytest.raises(TuneError, match="speed"):
        Objective.parse("success,speed")
    with pytest.raises(TuneError, match="either"):
        Objective.parse("success,time=1")


def test_the_cli_refuses_the_intended_mode_objective_for_a_task_without_one(tmp_path: Path) -> None:
    preset = Path(__file__).resolve().parents[3] / "presets" / "spot_reach_cpu.json"
    assert main(["tune", "--preset", str(preset), "--trials", "1", "--out", str(tmp_path)]) == 2


def test_the_panel_view_marks_the_best_trial_and_labels_every_trial(full_search) -> None:
    records = read_trials(full_search[0] / TRIALS_FILE)
    view = trials_view(records, time_limit_s=0.6)
    assert view.best["number"] == full_search[1]["best_trial"]
    assert len(view.success) == len(view.time_s) == len(view.share) == 5
    assert all(t <= 0.6 for t in view.time_s)
    assert set(view.options) == {trial_label(r) for r in records}
    assert json.dumps(view.best_markdown)  # plain text for the page
    image = scatter_image(records, 0.6, "arm")
    assert image is None or (image.ndim == 3 and image.shape[2] == 3)


def test_a_tune_job_reports_trials_done_and_the_best_success(tmp_path: Path, full_search) -> None:
    manager = JobManager(tmp_path)
    folder = manager.next_folder("tune", "toy")
    job = Job(id=folder.name, kind="tune", args=["tune"], output=str(full_search[0]), total=8, started=0.0)
    (folder / "job.json").write_text(json.dumps(asdict(job)))
    (folder / "exit.json").write_text(json.dumps({"code": None, "cancelled": True}))
    progress = manager.progress(manager.jobs()[0])
    records = read_trials(full_search[0] / TRIALS_FILE)
    assert (progress.state, progress.done, progress.total) == ("cancelled", 5, 8)
    assert progress.success_rate == max(r["scores"]["success_rate"] for r in records)


def test_searched_planner_settings_give_a_valid_planner_at_every_corner() -> None:
    dimensions = weight_dimensions("toy_push") + planner_dimensions(TINY)
    for corner in ("low", "high"):
        params = {d.name: getattr(d, corner) for d in dimensions}
        _, planner = candidate(dimensions, params, TINY)
        assert planner.sigma_min <= planner.sigma_max
        assert max(TINY.control_points, TINY.execution_steps) <= planner.horizon_steps <= 2 * TINY.horizon_steps
        assert planner.samples_per_tile == TINY.samples_per_tile  # K, the budget, is not searched
    start = start_params(dimensions, PRESET.full_weights(), TINY)
    assert candidate(dimensions, start, TINY) == (PRESET.full_weights(), TINY)


def test_a_folder_already_being_searched_is_refused(tmp_path: Path) -> None:
    with folder_lock(tmp_path), pytest.raises(FolderInUse, match=rf"in use by another process \(pid {os.getpid()};"):
        run_search(_request(tmp_path, 1), log=lambda _: None)
