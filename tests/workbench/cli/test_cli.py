"""The `smpc2rl` command as a user runs it: a real subprocess, real output."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from deploy.sim2sim import Disturbances
from tasks.strict import interval
from workbench.cli.main import build_parser, main
from workbench.cli.options import Options
from workbench.cli.planner_flags import planner_config
from workbench.planning.smpc import PlannerConfig


def smpc2rl(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "workbench.cli", *args], capture_output=True, text=True, timeout=300, check=False
    )


def test_demo_runs_the_spot_scene_and_reports_what_it_did() -> None:
    result = smpc2rl("demo", "--seconds", "1")
    assert result.returncode == 0, result.stderr
    assert "scene spot_box: nq=33 nv=31 nu=19" in result.stdout
    assert "t= 1.00 s  base (+0.3" in result.stdout  # walked about 0.4 m in the first second
    assert "box (+1.50, +0.00, 0.25) m" in result.stdout
    assert "real time), no overflow" in result.stdout


def test_bench_sim_prints_a_table_row_and_appends_json(tmp_path: Path) -> None:
    out = tmp_path / "bench.jsonl"
    result = smpc2rl("bench", "sim", "--scenes", "spot_box", "--worlds", "2", "--calls", "3", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "| mujoco |" in result.stdout
    row = json.loads(out.read_text().splitlines()[0])
    assert row["scene"] == "spot_box" and row["nworld"] == 2 and row["steps_per_second"] > 0


def test_bench_learner_times_each_precision_with_fp32_first(tmp_path: Path) -> None:
    out = tmp_path / "learner.jsonl"
    preset = "presets/toy_push_cpu.json"
    # batch 64: bf16 is timed as asked, also on a CPU where it is emulated and slow
    flags = ["--precisions", "fp32,bf16", "--updates", "3", "--batch-size", "64", "--out", str(out)]
    result = smpc2rl("bench", "learner", "--preset", preset, *flags)
    assert result.returncode == 0, result.stderr
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [row["precision"] for row in rows] == ["fp32", "bf16"]
    assert all(row["updates_per_s"] > 0 and row["batch_size"] == 64 for row in rows)
    assert rows[0]["training_runs_as"] == "fp32" and rows[1]["training_runs_as"] in ("fp32", "bf16")
    result = smpc2rl("bench", "learner", "--preset", preset, "--precisions", "fp32,fp16")
    assert result.returncode == 2 and "'fp16' is not one of fp32, tf32, bf16" in result.stderr


def test_plan_cut_off_by_its_wall_clock_cap_still_writes_a_summary(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    args = ("plan", "--task", "toy_push", "--samples", "16", "--parallel", "2", "--episodes", "1000")
    result = smpc2rl(*args, "--max-wall-s", "2", "--out", str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads(out.read_text())
    assert summary["tiles"] == summary["parallel"] == 2  # "parallel": the old key, kept for one release
    assert summary["unfinished"] == 2 and summary["episodes"] < 1000
    assert summary["success_rate_if_unfinished_fail"] <= summary["success_rate"]
    result = smpc2rl(*args, "--max-wall-s", "0")
    assert result.returncode == 2 and "--max-wall-s: 0: must lie in (0, 604800] seconds" in result.stderr


def test_bad_flags_name_the_field_and_the_allowed_values() -> None:
    result = smpc2rl("bench", "sim", "--backends", "jax")
    assert result.returncode == 2
    assert "backends: ['jax'] not in mujoco, warp" in result.stderr
    result = smpc2rl("bench", "sim", "--worlds", "0,4")
    assert result.returncode == 2 and "every value must be >= 1" in result.stderr
    result = smpc2rl("demo", "--seconds", "-1")
    assert result.returncode == 2 and "must lie in (0, 3600] seconds" in result.stderr


def test_missing_asset_pack_is_a_clear_error_not_a_traceback(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "workbench.cli", "assets", "verify", "judo-rai"],
        capture_output=True,
        text=True,
        env={"SMPC2RL_ASSET_CACHE": str(tmp_path), "PATH": "/usr/bin:/bin"},
        check=False,
    )
    assert result.returncode == 2
    assert "judo-rai==0.1.0 is not in the cache" in result.stderr
    assert "smpc2rl assets fetch" in result.stderr
    assert "Traceback" not in result.stderr


def _subcommands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """Every command line that ends in a leaf command: ("plan",), ("bench", "sim"), ..."""
    found = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                found += _subcommands(child, (*prefix, name)) or [(*prefix, name)]
    return found


def test_every_command_prints_its_help(capsys: pytest.CaptureFixture[str]) -> None:
    commands = _subcommands(build_parser())
    assert ("plan",) in commands and ("bench", "plan") in commands and ("deploy", "sim2sim") in commands
    for command in commands:
        with pytest.raises(SystemExit) as done:
            main([*command, "--help"])
        assert done.value.code == 0, command
        assert f"usage: smpc2rl {' '.join(command)}" in capsys.readouterr().out


def test_a_bound_from_a_model_field_stops_the_flag_naming_it_and_its_range(
    capsys: pytest.CaptureFixture[str],
) -> None:
    bounds = PlannerConfig.model_fields["samples_per_tile"].metadata
    assert [b.ge for b in bounds if hasattr(b, "ge")] == [1] and [b.le for b in bounds if hasattr(b, "le")] == [65536]
    for command in (["plan", "--task", "toy_push"], ["bench", "plan"], ["tune", "--preset", "toy_push_cpu"]):
        with pytest.raises(SystemExit) as done:
            main([*command, "--samples-per-tile", "0"])
        assert done.value.code == 2
        assert "argument --samples-per-tile/--samples: 0: must lie in [1, 65536]" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "--preset", "toy_push_cpu", "--steps", "1", "--batch-size", "1"])  # TD3Config: ge=2
    assert "argument --batch-size: 1: must lie in [2, 1048576]" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["plan", "--task", "toy_push", "--cem-elite-fraction", "nan"])
    assert "argument --cem-elite-fraction: nan: must be a finite number" in capsys.readouterr().err
    for command in (["serve"], ["bench", "ui"]):
        with pytest.raises(SystemExit):
            main([*command, "--render-hz", "61"])
        assert "argument --render-hz: 61: must lie in [1, 60]" in capsys.readouterr().err
        assert build_parser().parse_args([*command, "--render-hz", "10"]).render_hz == 10


def test_bounds_and_defaults_without_a_settings_model_are_declared_once(capsys: pytest.CaptureFixture[str]) -> None:
    latency = Disturbances.model_fields["latency_cycles"]
    assert interval(latency) == "[0, 4]"
    args = build_parser().parse_args(["deploy", "sim2sim", "--policy", "p.onnx"])
    defaults = Disturbances()
    assert (args.position_noise, args.velocity_noise, args.latency) == (
        defaults.position_noise_m,
        defaults.velocity_noise,
        defaults.latency_cycles,
    )
    with pytest.raises(SystemExit) as done:
        main(["deploy", "sim2sim", "--policy", "p.onnx", "--latency", "5"])
    assert done.value.code == 2
    assert f"argument --latency: 5: must lie in {interval(latency)}" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["tune", "--preset", "toy_push_cpu", "--startup-trials", "-1"])
    assert "argument --startup-trials: -1: must be >= 0" in capsys.readouterr().err
    seeds = Options.model_fields["seeds"]
    assert interval(seeds) == ">= 1" and seeds.description


def _help(command: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit):
        main([*command, "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_planner_help_shows_the_defaults_the_command_starts_from(capsys: pytest.CaptureFixture[str]) -> None:
    text = _help(["bench", "plan"], capsys)  # no --preset: PlannerConfig()
    assert "K: rollouts per problem; [1, 65536] (default: 256)" in text
    assert "preset's" not in text
    text = _help(["plan"], capsys)
    assert "planner (default: the preset's)" in text and "(default: the preset's, else 256)" in text


def test_old_flag_spellings_still_parse_the_same_and_say_they_are_deprecated(
    capsys: pytest.CaptureFixture[str],
) -> None:
    parse = build_parser().parse_args
    old = parse(["collect", "--preset", "P", "--samples", "300", "--tiles", "4"])
    assert (old.dataset_samples, old.tiles) == (300, 4)
    assert capsys.readouterr().err == "smpc2rl: --samples is deprecated; use --dataset-samples\n"
    new = parse(["collect", "--preset", "P", "--dataset-samples", "300", "--tiles", "4"])
    assert vars(new) == vars(old) and capsys.readouterr().err == ""
    plan = parse(
        ["plan", "--task", "toy_push", "--samples", "16", "--parallel", "2", "--horizon", "20", "--execute", "5"]
    )
    assert (plan.samples_per_tile, plan.tiles, plan.horizon_steps, plan.execution_steps) == (16, 2, 20, 5)
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "smpc2rl: --samples is deprecated; use --samples-per-tile",
        "smpc2rl: --parallel is deprecated; use --tiles",
        "smpc2rl: --horizon is deprecated; use --horizon-steps",
        "smpc2rl: --execute is deprecated; use --execution-steps",
    ]
    assert parse(["run-preset", "P", "--samples", "7000"]).dataset_samples == 7000
    assert parse(["bench", "plan", "--samples", "8"]).samples_per_tile == 8
    assert parse(["tune", "--preset", "P", "--samples", "8"]).samples_per_tile == 8


def test_optimizer_flags_set_the_named_rules_settings_over_the_presets() -> None:
    parse = build_parser().parse_args
    base = PlannerConfig(optimizer={"name": "cem", "elite_fraction": 0.3})
    config = planner_config(parse(["plan", "--samples-per-tile", "16"]), base)
    assert config.samples_per_tile == 16 and config.optimizer == base.optimizer  # the preset's rule and settings
    config = planner_config(parse(["plan", "--cem-elite-fraction", "0.2"]), base)
    assert config.optimizer.elite_fraction == 0.2
    config = planner_config(parse(["plan", "--optimizer", "mppi", "--mppi-temperature", "2"]), base)
    assert config.optimizer.name == "mppi" and config.optimizer.temperature == 2
    with pytest.raises(ValueError, match="--mppi-temperature is a setting of the mppi optimizer, not of cem"):
        planner_config(parse(["plan", "--mppi-temperature", "2"]), base)


def test_train_logs_its_wall_clock_stop_on_stderr_and_keeps_stdout_for_its_result(tmp_path: Path) -> None:
    """Progress (the bar) and log lines go to stderr; stdout is the summary a script reads."""
    args = ("train", "--preset", "presets/toy_push_cpu.json", "--no-expert", "--steps", "100000")
    result = smpc2rl(*args, "--max-wall-s", "3", "--out", str(tmp_path / "run"))
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["complete"] is False
    assert re.search(r"^smpc2rl: stopped at step \d+/100000: wall-clock limit 3 s$", result.stderr, re.MULTILINE)
