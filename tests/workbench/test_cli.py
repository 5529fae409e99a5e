"""The `smpc2rl` command as a user runs it: a real subprocess, real output."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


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
    result = smpc2rl(
        "bench", "learner", "--preset", preset, "--precisions", "fp32,bf16", "--updates", "3", "--out", str(out)
    )
    assert result.returncode == 0, result.stderr
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [row["precision"] for row in rows] == ["fp32", "bf16"]
    assert all(row["updates_per_s"] > 0 and row["batch_size"] == 512 for row in rows)
    result = smpc2rl("bench", "learner", "--preset", preset, "--precisions", "fp32,fp16")
    assert result.returncode == 2 and "'fp16' is not one of fp32, tf32, bf16" in result.stderr


def test_plan_cut_off_by_its_wall_clock_cap_still_writes_a_summary(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    args = ("plan", "--task", "toy_push", "--samples", "16", "--parallel", "2", "--episodes", "1000")
    result = smpc2rl(*args, "--max-wall-s", "2", "--out", str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads(out.read_text())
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
