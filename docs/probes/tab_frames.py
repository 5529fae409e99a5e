"""How many frames a software-drawn tab of the page draws, and what they cost its GPU process.

A headless Chromium tab (SwiftShader WebGL, as on a machine without a GPU) on the page as
`serve` runs it (paced to real time, at the preset's K, adaptive K off), the plant moving.
For each setting: the animation frames per second a counting page callback gets (the
rate at which the browser runs frames, which the frame cap holds back; the counter keeps
frames coming by itself, so "nothing moving" is its own rate, not an idle tab's), the CPU
cores Chromium's GPU process (where SwiftShader draws) and renderer process (the page's
JavaScript) used, read from /proc, and the planner's "could run at" factor. The settings:

- the drawn parts one by one (nothing moving, the plant's poses, the readouts, the elite
  ghosts, the top-k traces), with the frame cap off and the traces joined at every planned
  step, as first measured: where a frame's cost comes from;
- the frame cap (`workbench.ui.frame_cap`) off and on, with the ghosts and traces hidden, at
  `--render-hz` redraws per second;
- the page as served at its own redraw rate, everything drawn, as before the software
  tab's economies (no script, the traces at every step) and with them (the script's frame
  cap and half pixel ratio, the traces at the backend's `TRACE_STEP_STRIDE`).

    python docs/probes/tab_frames.py [--settings parts,cap,served] [--preset P] [--window-s S]
        [--rounds N] [--render-hz HZ] [--port PORT]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch
from page_drawing_parts import PARTS, draw_only, first_measured, unchanged_page
from playwright.sync_api import sync_playwright

import workbench.ui.app as page_module
from workbench.planning.sim_spec import SimSpec
from workbench.presets import load_preset
from workbench.ui.frame_cap import with_frame_cap

FRAMES = """(seconds) => new Promise((done) => {
  let frames = 0;
  const started = performance.now();
  const count = () => {
    frames++;
    if (performance.now() - started < 1000 * seconds) requestAnimationFrame(count);
    else done(frames / seconds);
  };
  requestAnimationFrame(count);
})"""
CAP = {"cap off": unchanged_page, "cap on": with_frame_cap}


def hide_plan(app: page_module.WorkbenchApp) -> None:
    """The frame cap's comparison: the poses and readouts only."""
    app.show_ghosts.value = app.show_rollouts.value = False


# name -> (the page requests' answer, an adjustment of the app)
ECONOMY = {
    "before: no script, traces at every step": (unchanged_page, first_measured),
    "now: frame cap, half pixel ratio, traces at the stride": (with_frame_cap, lambda app: None),
}


def chromium_cores() -> dict[str, float]:
    """CPU seconds so far of the live Chromium processes, by process type (--type=...)."""
    ticks, seconds = os.sysconf("SC_CLK_TCK"), {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as cmdline:
                words = cmdline.read().replace(b"\0", b" ").split()
            if not words or b"chrom" not in words[0]:
                continue
            kind = next((w.split(b"=", 1)[1].decode() for w in words if w.startswith(b"--type=")), "browser")
            with open(f"/proc/{pid}/stat") as stat:
                fields = stat.read().rsplit(")", 1)[1].split()
            seconds[kind] = seconds.get(kind, 0.0) + (int(fields[11]) + int(fields[12])) / ticks
        except (OSError, IndexError):
            continue  # a process that ended while being read
    return seconds


def measure(app: page_module.WorkbenchApp, page: object, seconds: float) -> dict[str, float]:
    before, started = chromium_cores(), time.perf_counter()
    factors = [app.live.snapshot.real_time_factor] if app.live.snapshot else []
    frames = page.evaluate(FRAMES, seconds)
    factors += [app.live.snapshot.real_time_factor] if app.live.snapshot else []
    elapsed, after = time.perf_counter() - started, chromium_cores()
    used = {kind: (after.get(kind, 0.0) - before.get(kind, 0.0)) / elapsed for kind in ("gpu-process", "renderer")}
    return {"frames/s": frames, **used, "could run at": statistics.fmean(factors) if factors else float("nan")}


def served(preset: Path, port: int, render_hz: int | None) -> page_module.WorkbenchApp:
    app = page_module.WorkbenchApp(
        load_preset(preset),
        SimSpec(),
        port=port,
        idle_without_clients=False,
        adaptive_samples=False,
        render_hz=render_hz,
    )
    app.start()
    return app


def report(title: str, rows: dict[str, list[dict[str, float]]]) -> None:
    print(title)
    for name, runs in rows.items():
        mean = {key: statistics.fmean(run[key] for run in runs) for key in runs[0]}
        each = "; ".join(f"{run['frames/s']:.1f}, {run['gpu-process']:.2f}, {run['could run at']:.2f}x" for run in runs)
        print(
            f"  {name}: {mean['frames/s']:.1f} frames/s, GPU process {mean['gpu-process']:.2f} cores, "
            f"renderer {mean['renderer']:.2f}, could run at {mean['could run at']:.2f}x (each run: {each})"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="presets/spot_box_push_cpu.json")
    parser.add_argument("--window-s", type=float, default=6.0, help="seconds per measurement")
    parser.add_argument("--rounds", type=int, default=2, help="measurements per setting, alternating")
    parser.add_argument("--render-hz", type=int, default=5, help="redraws per second of the cap's comparison")
    parser.add_argument("--port", type=int, default=8091)
    parser.add_argument("--settings", default="parts,cap,served", help="which comparisons to run, comma-separated")
    args = parser.parse_args()
    torch.set_num_threads(1)  # MuJoCo's pool owns the cores, as in the CLI
    with sync_playwright() as driver:
        chromium = shutil.which("chromium") or "/usr/bin/chromium"
        browser = driver.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--use-gl=swiftshader"])
        settings = args.settings.split(",")
        if "parts" in settings:
            app = served(Path(args.preset), args.port, None)
            first_measured(app)  # the parts as they were measured
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(app.url)
            page.wait_for_timeout(8000)  # the page's load and the first plans
            parts: dict[str, list[dict[str, float]]] = {name: [] for name in PARTS}
            readouts = app._readouts
            for _ in range(args.rounds):
                for name, drawn in PARTS.items():
                    draw_only(app, readouts, *drawn)
                    page.wait_for_timeout(1500)
                    parts[name].append(measure(app, page, args.window_s))
            page.close()
            app.stop()
            report(f"drawn parts, frame cap off, {app.render_hz} redraws/s:", parts)
        if "cap" in settings:
            capped: dict[str, list[dict[str, float]]] = {name: [] for name in CAP}
            for _ in range(args.rounds):
                for name, answer in CAP.items():
                    capped[name].append(measured_page(browser, args, answer, hide_plan, args.render_hz))
            report(f"frame cap, ghosts and traces hidden, {args.render_hz} redraws/s:", capped)
        if "served" in settings:
            economy: dict[str, list[dict[str, float]]] = {name: [] for name in ECONOMY}
            for _ in range(args.rounds):
                for name, (answer, adjust) in ECONOMY.items():
                    economy[name].append(measured_page(browser, args, answer, adjust, render_hz=None))
            report("the page as served, everything drawn, its own redraw rate:", economy)
        browser.close()


def measured_page(
    browser: object,
    args: argparse.Namespace,
    answer: Callable[..., object],
    adjust: Callable[[page_module.WorkbenchApp], None],
    render_hz: int | None,
) -> dict[str, float]:
    """One page served with `answer` for page requests, `adjust`ed, then measured; at
    `render_hz` redraws/s (None: the backend's default)."""
    page_module.with_frame_cap = answer  # what the page's server answers page requests with
    app = served(Path(args.preset), args.port, render_hz)
    adjust(app)
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(app.url)
    page.wait_for_timeout(8000)
    try:
        return measure(app, page, args.window_s)
    finally:
        page.close()
        app.stop()


if __name__ == "__main__":
    main()
