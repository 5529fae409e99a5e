"""`smpc2rl bench ui`: what drawing the page costs the planner.

The workbench runs unpaced (as fast as it can plan) with a headless Chromium tab
connected, with scene rendering switched off and on in alternating windows; the replan
rates of the two are the cost of rendering (ghosts, traces, plant poses, plots at the
page's redraw rate, `--render-hz`). Both
phases share the machine with the browser, as a user's laptop would; headless Chromium
renders WebGL in software on the CPU, so on a machine without a GPU the browser's own
drawing is part of the cost. `--no-browser` measures the server's side alone. The gaps
between plant snapshots (median, 95th percentile) say how steadily the scene moves.

Then the page as `serve` runs it (paced to real time, adaptive K on the CPU), for the
figures a user reads off its status line: the planner's "could run at" factor, the
plant's rate and the K in use, as medians over the snapshots of one window.
"""

from __future__ import annotations

import json
import shutil
import statistics
import time
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path

from tasks.robots.base import CONTROL_DT
from workbench.benches.sim import append_row, device_name
from workbench.planning.sim_spec import SimSpec
from workbench.presets import load_preset
from workbench.ui.app import WorkbenchApp

ROUNDS = 5
SETTLE_REPLANS = 3
SETTLE_TIMEOUT_S = 300.0  # the most a first compilation may take before timing starts anyway


@contextmanager
def _browser_tab(url: str, wanted: bool):
    """A headless Chromium tab on the page, if wanted and Playwright and Chromium are present."""
    chromium = shutil.which("chromium") if wanted else None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None
    if chromium is None or sync_playwright is None:
        yield False
        return
    with sync_playwright() as driver:
        browser = driver.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--use-gl=swiftshader"])
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto(url)
        yield True
        browser.close()


def _settle(app: WorkbenchApp, seconds: float) -> None:
    """Page load and the first plans, before anything is timed: at least 5 s (or the
    window), and until three replans are done, which with `--compile-step` includes the
    compilation (tens of seconds on a cold cache)."""
    started = time.perf_counter()
    while app.live.plans < SETTLE_REPLANS and time.perf_counter() - started < SETTLE_TIMEOUT_S:
        if app.live.error:
            raise RuntimeError(f"the page's planner stopped: {app.live.error}")
        time.sleep(0.05)
    time.sleep(max(0.0, min(5.0, seconds) - (time.perf_counter() - started)))


def _replans_per_s(app: WorkbenchApp, seconds: float, gaps: list[float]) -> float:
    """Replans per second over the window; appends the gaps between plant snapshots."""
    start_plans, started = app.live.plans, time.perf_counter()
    last, seen = app.live.snapshot, time.perf_counter()
    while time.perf_counter() - started < seconds:
        if app.live.snapshot is not last:
            now = time.perf_counter()
            gaps.append(now - seen)
            last, seen = app.live.snapshot, now
        time.sleep(0.002)
    return (app.live.plans - start_plans) / (time.perf_counter() - started)


def bench_ui(
    preset_path: Path,
    sim: SimSpec,
    seconds: float,
    port: int,
    out: str | None,
    browser: bool = True,
    keep_real_time: bool = False,
    render_hz: int | None = None,
) -> dict:
    app = WorkbenchApp(
        load_preset(preset_path),
        sim,
        port=port,
        realtime=False,
        adaptive_samples=False,
        render_hz=render_hz,
        idle_without_clients=False,
    )
    app.start()
    try:
        with _browser_tab(app.url, browser) as connected:
            _settle(app, seconds)
            rates: dict[bool, list[float]] = {False: [], True: []}
            gaps: list[float] = []
            for _ in range(ROUNDS):  # alternate, so slow drifts (episode phases, heat) hit both alike
                for rendering in (False, True):
                    app.render_enabled = rendering
                    rates[rendering].append(_replans_per_s(app, seconds / ROUNDS, gaps))
            bare, drawn = statistics.fmean(rates[False]), statistics.fmean(rates[True])
    finally:
        app.stop()
    row = {
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
        "preset": app.preset.name,
        "backend": sim.backend,
        "device": device_name(sim.backend, app.live.plant.device),
        **sim.rollout.record(),
        **sim.execution(),
        "browser_connected": connected,
        "render_hz": app.render_hz,
        "replans_per_s_without_rendering": round(bare, 3),
        "replans_per_s_with_rendering": round(drawn, 3),
        "rendering_cost": round(1 - drawn / bare, 3) if bare else None,
        # How steadily the plant (and so the drawing) moves: gaps between executed steps.
        "plant_update_gap_median_ms": round(1000 * statistics.median(gaps), 1) if gaps else None,
        "plant_update_gap_p95_ms": round(1000 * sorted(gaps)[int(0.95 * len(gaps))], 1) if gaps else None,
    }
    row["served_keep_real_time"] = keep_real_time
    row.update(_as_served(preset_path, sim, seconds, port, browser, keep_real_time, render_hz))
    print(json.dumps(row))
    append_row(out, row)
    return row


def _as_served(
    preset_path: Path,
    sim: SimSpec,
    seconds: float,
    port: int,
    browser: bool,
    keep_real_time: bool,
    render_hz: int | None,
) -> dict:
    """The status line's own numbers on the page `serve` starts (paced, adaptive K)."""
    app = WorkbenchApp(
        load_preset(preset_path),
        sim,
        port=port,
        idle_without_clients=False,
        keep_real_time=keep_real_time,
        render_hz=render_hz,
    )
    app.start()
    readouts: list[tuple[float, float, int]] = []
    try:
        with _browser_tab(app.url, browser):
            _settle(app, seconds)  # and adaptive K settles
            started, last, steps_before = time.perf_counter(), None, app.live.executed_steps
            while time.perf_counter() - started < seconds:
                snapshot = app.live.snapshot
                if snapshot is not None and snapshot is not last:
                    readouts.append(
                        (snapshot.real_time_factor, min(1.0, snapshot.plant_rate), snapshot.samples_per_tile)
                    )
                    last = snapshot
                time.sleep(0.01)
            executed_s = (app.live.executed_steps - steps_before) * CONTROL_DT
            measured_plant = executed_s / (time.perf_counter() - started)
        asked = app.live.config.samples_per_tile
    finally:
        app.stop()
    if not readouts:
        return {"served_readouts": 0}
    planner, plant, samples = (sorted(column) for column in zip(*readouts, strict=True))
    middle = len(readouts) // 2
    return {
        "served_readouts": len(readouts),
        "served_planner_real_time_factor": round(planner[middle], 3),
        "served_plant_real_time_factor": round(plant[middle], 3),
        # Plant time the executor really covered per second of wall time (episode restarts
        # and a busy machine included), where the one above is the rate it was paced to.
        "served_plant_measured_real_time_factor": round(measured_plant, 3),
        "served_samples_per_tile": samples[middle],
        "served_samples_per_tile_asked": asked,
    }
