"""`smpc2rl run-preset` on the toy preset, end to end on the CPU, then resumed.

The first run is the session's `toy_preset_run`, started in the background (tests/conftest.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.toy_run import TOY_PRESET, Finished, run_preset
from workbench.pipeline.run_preset import _verdicts
from workbench.pipeline.run_preset import run_preset as run_preset_stages
from workbench.presets import load_preset

PRESET = TOY_PRESET


@pytest.mark.slow
def test_toy_preset_runs_end_to_end_meets_its_thresholds_resumes_and_trains_on(toy_preset_run: Finished) -> None:
    out, first = toy_preset_run.out, toy_preset_run.result
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    assert report["passed"] and report["preset_hash"] == load_preset(PRESET).content_hash
    for plot in ("training", "completion_times", "contact_modes"):
        assert (out / "plots" / f"{plot}.png").stat().st_size > 1000
    assert "![training](plots/training.png)" in (out / "report.md").read_text()
    assert report["command"] == "smpc2rl run-preset toy_push_cpu --budget small" and report["date"]
    assert f"Made on {report['date']} by `{report['command']}`" in (out / "report.md").read_text()
    episodes = (out / "eval_episodes.jsonl").read_text().splitlines()
    assert len(episodes) == report["policy"]["episodes"] and "slow tail" in (out / "report.md").read_text()
    assert report["sim2sim"]["success_rate"] >= 0.8
    second = run_preset(out)
    assert second.returncode == 0, second.stderr[-3000:]
    for stage in ("teacher.json", "dataset.done.json", "train.done.json", "sim2sim.json"):
        assert f"{stage} exists for this preset and budget; skipped" in second.stderr
    longer = run_preset(out, "--train-steps", "4100")  # the budget's is 4000: trains the policy on
    assert longer.returncode == 0, longer.stderr[-3000:]
    assert "dataset.done.json exists" in longer.stderr and "train.done.json exists" not in longer.stderr
    assert json.loads((out / "report.json").read_text())["training"]["env_steps"] == 4100
    other_size = run_preset(out, "--dataset-samples", "7000")  # the budget's is 6000: not in this folder
    assert other_size.returncode != 0 and "samples=7000" in other_size.stderr and "--out" in other_size.stderr


def test_missed_thresholds_are_named() -> None:
    preset = load_preset(PRESET)
    strict = preset.model_copy(update={"thresholds": preset.thresholds.model_copy(update={"policy_time_ratio": 0.5})})
    teacher = {"success_rate": 1.0, "completion_time_mean_s": 0.4}
    policy = {"policy_success_rate": 0.95, "policy_completion_time_mean_s": 0.3}
    verdicts = {v.name: v for v in _verdicts(strict, teacher, policy)}
    assert verdicts["teacher_success"].passed and verdicts["policy_success"].passed
    assert not verdicts["policy_time_ratio"].passed and verdicts["policy_time_ratio"].measured == pytest.approx(0.75)


def test_the_reports_command_names_every_flag_that_changed_its_numbers() -> None:
    from dataclasses import asdict

    from workbench.pipeline.budgets import BUDGETS
    from workbench.pipeline.report import reproducing_command

    shipped = load_preset(PRESET)
    report = {
        "preset": shipped.name, "preset_hash": shipped.content_hash, "budget": "cpu", "backend": "mujoco",
        "budget_settings": asdict(BUDGETS["cpu"]),
    }  # fmt: skip
    assert reproducing_command(report) == f"smpc2rl run-preset {shipped.name} --budget cpu"
    changed = {**asdict(BUDGETS["cpu"]), "samples": 123, "train_steps": 456}
    edited = {**report, "preset_hash": "another", "backend": "warp", "budget_settings": changed, "train_wall_s": 60.0}
    assert reproducing_command(edited) == (
        "smpc2rl run-preset <run folder>/preset.json --budget cpu --backend warp --dataset-samples 123 "
        "--train-steps 456 --train-wall-s 60"
    )


def test_a_preset_that_needs_recovery_data_is_refused_before_anything_runs(tmp_path: Path) -> None:
    preset = load_preset("presets/spot_box_push_cpu_recovery.json")
    with pytest.raises(ValueError, match="recovery_fraction needs a recovery dataset"):
        run_preset_stages(preset, "small", tmp_path / "out")
    assert not (tmp_path / "out").exists()
