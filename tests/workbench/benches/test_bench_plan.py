"""`bench plan` at collection scale: the row says what was timed and its bound follows from it."""

from __future__ import annotations

import json

from workbench.benches.plan import bench_plan
from workbench.planning.sim_spec import SimSpec
from workbench.planning.smpc import PlannerConfig


def test_tiled_recorded_row(tmp_path):
    out = tmp_path / "rows.jsonl"
    config = PlannerConfig(samples_per_tile=8, horizon_steps=10, control_points=4, execution_steps=5)
    row = bench_plan("toy_push", SimSpec("mujoco"), config, replans=2, out=str(out), tiles=3, record=True)
    assert json.loads(out.read_text()) == row
    assert (row["tiles"], row["recorded"]) == (3, True)
    expected = 3 * 5 * 3600 / (row["replan_ms"] / 1000)
    assert abs(row["samples_per_h_bound"] - expected) / expected < 0.01
