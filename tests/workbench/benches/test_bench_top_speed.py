"""bench top-speed: the walking controller at full command, the floor under every task time."""

from __future__ import annotations

import json
from pathlib import Path

from workbench.benches.top_speed import DIRECTIONS, distance_curve
from workbench.cli.main import main


def test_spot_walks_no_faster_than_its_command_and_fastest_on_the_diagonal(tmp_path: Path) -> None:
    out = tmp_path / "speed.jsonl"
    assert main(["bench", "top-speed", "--task", "spot_reach", "--seconds", "3", "--out", str(out)]) == 0
    (row,) = [json.loads(line) for line in out.read_text().splitlines()]
    assert set(DIRECTIONS) <= set(row)
    speeds = {name: row[name]["steady_speed_m_per_s"] for name in DIRECTIONS}
    # Spot's command is at most 0.7 m/s per axis: under 0.7 along one, under 0.99 diagonally.
    assert 0.4 < speeds["forward"] <= 0.7 and 0.4 < speeds["sideways"] <= 0.7
    assert max(speeds["forward"], speeds["sideways"]) < speeds["diagonal"] <= 0.7 * 2**0.5
    distances = row["diagonal"]["distance_m_every_0.2_s"]
    assert len(distances) == 15 and distances == sorted(distances)
    assert main(["bench", "top-speed", "--seconds", "1"]) == 2  # shorter than the steady window: refused


def test_the_curve_starts_at_rest() -> None:
    curve = distance_curve("spot_reach", DIRECTIONS["forward"], 0.1)
    assert len(curve) == 5 and curve[0] < 0.01  # the command ramps from zero at its acceleration bound
