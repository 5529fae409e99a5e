"""The workbench server without a browser: it rests while no tab is open and wakes for one.

A plain websocket client stands in for a tab (tests/workbench/tabs.py).
"""

from __future__ import annotations

import time
from pathlib import Path

from polling import PAGE_TIMEOUT_S, until
from tabs import free_port, open_tab, websocket_url

from workbench.presets import load_preset
from workbench.ui.app import WorkbenchApp

PRESET = Path(__file__).resolve().parents[2] / "presets" / "toy_push_cpu.json"


def test_the_planner_rests_without_a_tab_and_plans_while_one_is_open(tmp_path: Path) -> None:
    app = WorkbenchApp(load_preset(PRESET), port=free_port(), presets_dir=tmp_path, runs_dir=tmp_path / "runs")
    assert app.shadows is False  # the CPU backend draws a light scene
    app.start()
    try:
        until(lambda: app.live.idle, PAGE_TIMEOUT_S, "the planner to rest with no tab open")
        with open_tab(websocket_url(app.url)):
            until(lambda: not app.live.idle, PAGE_TIMEOUT_S, "the planner to wake for a tab")
            plans = app.live.plans
            until(lambda: app.live.plans > plans + 2, PAGE_TIMEOUT_S, "replans while the tab is open")
        until(lambda: app.live.idle, PAGE_TIMEOUT_S, "the planner to rest again once the tab closed")
        resting = app.live.plans
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:  # at most the replan in flight finishes
            assert app.live.plans <= resting + 1
            time.sleep(0.05)
    finally:
        app.stop()
