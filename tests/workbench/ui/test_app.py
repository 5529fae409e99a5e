"""The workbench server without a browser: it rests while no tab is open and wakes for one,
its planner widgets follow the planner's settings models, and it redraws at its rate.

A plain websocket client stands in for a tab (tests/workbench/tabs.py).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from tests.workbench.polling import PAGE_TIMEOUT_S, until
from tests.workbench.tabs import free_port, open_tab, websocket_url
from workbench.planning.optimizers import OPTIMIZERS
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset, load_preset
from workbench.ui.app import PAGE_MAX_SAMPLES_PER_TILE, WorkbenchApp
from workbench.ui.controls import field_bounds
from workbench.ui.redraw import DEFAULT_RENDER_HZ, MAX_RENDER_HZ, TRACE_STEP_STRIDE

PRESET = Path(__file__).resolve().parents[3] / "presets" / "toy_push_cpu.json"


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


def test_planner_widgets_follow_the_model_and_the_optimizer_sends_its_nested_settings(tmp_path: Path) -> None:
    app = WorkbenchApp(load_preset(PRESET), port=free_port(), presets_dir=tmp_path, runs_dir=tmp_path / "runs")
    try:  # the planner thread is not started: edits land in the live settings at once
        for name, widget in app.planner_widgets.items():
            low, high = field_bounds(PlannerConfig, name)
            assert widget.min == (low or 0.0)
            assert widget.max == (PAGE_MAX_SAMPLES_PER_TILE if name == "samples_per_tile" else high)
        controls = app.optimizer_controls
        assert tuple(controls.choice.options) == tuple(OPTIMIZERS)
        controls.choice.value = "cem"
        assert app.live.config.optimizer.name == "cem"
        assert controls.folders["cem"].visible and not controls.folders["mppi"].visible
        controls.settings["cem"]["elite_fraction"].value = 0.25
        assert app.live.config.optimizer.model_dump() == {"name": "cem", "elite_fraction": 0.25}
        preset = app.current_preset("mppi")
        planner = {**preset.planner.model_dump(), "optimizer": {"name": "mppi", "temperature": 0.5}}
        app.apply_preset(Preset(**{**preset.model_dump(), "planner": planner}))
        assert controls.choice.value == "mppi" and controls.settings["mppi"]["temperature"].value == 0.5
        assert app.live.config.optimizer.model_dump() == {"name": "mppi", "temperature": 0.5}
    finally:
        app.tune.stop()
        app.server.stop()


def test_the_page_redraws_at_its_rate_and_its_slider_changes_it(tmp_path: Path) -> None:
    app = WorkbenchApp(
        load_preset(PRESET), port=free_port(), presets_dir=tmp_path, runs_dir=tmp_path / "runs", render_hz=2
    )
    assert app.render_hz_slider.value == 2 and app.render_hz_slider.max == MAX_RENDER_HZ
    draws: list[float] = []
    draw = app._draw
    app._draw = lambda snapshot: (draws.append(time.monotonic()), draw(snapshot))
    window_s = 3.0

    def drawn_in_a_window() -> int:
        before = len(draws)
        time.sleep(window_s)
        return len(draws) - before

    app.start()
    try:
        with open_tab(websocket_url(app.url)):
            until(lambda: len(draws) >= 2, PAGE_TIMEOUT_S, "the scene to be drawn")
            # never faster than asked, though the toy plant moves 50 times a second
            assert drawn_in_a_window() <= window_s * 2 + 1
            app.render_hz_slider.value = 30
            assert app.render_hz == 30
            assert drawn_in_a_window() > window_s * 2 + 1  # the loop reads the rate on every pass
            app.render_hz_slider.value = 0  # a browser need not keep to the slider's bounds
            assert app.render_hz == 1
    finally:
        app.stop()


def test_the_redraw_rate_defaults_by_backend_and_is_bounded(tmp_path: Path) -> None:
    app = WorkbenchApp(load_preset(PRESET), port=free_port(), presets_dir=tmp_path, runs_dir=tmp_path / "runs")
    try:
        assert app.render_hz == DEFAULT_RENDER_HZ["mujoco"] < DEFAULT_RENDER_HZ["warp"]
    finally:
        app.tune.stop()
        app.server.stop()
    for wrong in (0, MAX_RENDER_HZ + 1):
        with pytest.raises(ValueError, match=rf"render_hz={wrong} must be within \[1, {MAX_RENDER_HZ}\]"):
            WorkbenchApp(
                load_preset(PRESET), port=free_port(), presets_dir=tmp_path, runs_dir=tmp_path / "runs", render_hz=wrong
            )


def test_on_the_cpu_the_traces_join_every_strided_planned_step_and_the_last(tmp_path: Path) -> None:
    app = WorkbenchApp(load_preset(PRESET), port=free_port(), presets_dir=tmp_path, runs_dir=tmp_path / "runs")
    assert app.trace_stride == TRACE_STEP_STRIDE["mujoco"] > TRACE_STEP_STRIDE["warp"] == 1
    app.start()
    try:
        with open_tab(websocket_url(app.url)):
            until(lambda: app.traces is not None, PAGE_TIMEOUT_S, "the traces to be drawn")
            with app._scene_lock:  # the drawing loop waits: these traces are the snapshot's
                snapshot = app.live.snapshot
                assert np.isfinite(snapshot.costs).any()  # a plan with traces to draw
                app._draw_traces(snapshot)
                segments = np.asarray(app.traces.points)
        points = snapshot.trace.points[0].numpy()  # (K, T, P, 3)
        steps, count = points.shape[1], points.shape[2]
        drawn = sorted({*range(0, steps, app.trace_stride), steps - 1})
        assert drawn[-1] == steps - 1 and drawn[1] == app.trace_stride
        per_trace = (len(drawn) - 1) * count
        assert len(segments) % per_trace == 0 and 0 < len(segments) // per_trace <= int(app.top_k.value)
        first = segments[:per_trace].reshape(len(drawn) - 1, count, 2, 3)
        cheapest = points[np.argmin(np.where(np.isfinite(snapshot.costs), snapshot.costs, np.inf))]
        np.testing.assert_allclose(first[:, :, 0], cheapest[drawn[:-1]], atol=1e-6)
        np.testing.assert_allclose(first[:, :, 1], cheapest[drawn[1:]], atol=1e-6)
    finally:
        app.stop()
