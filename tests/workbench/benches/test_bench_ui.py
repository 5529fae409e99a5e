"""`smpc2rl bench ui`: the replan rates with and without drawing, and the status line's own
figures on the page as `serve` runs it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.workbench.tabs import free_port
from workbench.benches.ui import bench_ui
from workbench.planning.sim_spec import CPU_SIM

PRESET = Path(__file__).resolve().parents[3] / "presets" / "toy_push_cpu.json"


@pytest.mark.slow
def test_the_row_holds_both_rates_and_the_served_pages_readout(tmp_path: Path) -> None:
    out = tmp_path / "ui.jsonl"
    row = bench_ui(PRESET, CPU_SIM, 2.0, free_port(), str(out), browser=False)
    assert json.loads(out.read_text()) == row
    assert row["replans_per_s_without_rendering"] > 0 and row["replans_per_s_with_rendering"] > 0
    assert row["served_readouts"] > 0 and row["served_planner_real_time_factor"] > 0
    assert 0 < row["served_plant_real_time_factor"] <= 1.0
    assert 1 <= row["served_samples_per_tile"] <= row["served_samples_per_tile_asked"] == 64
