"""What each part of the page's drawing costs the planner, with a browser tab drawing it.

`bench ui` switches all scene rendering off and on; this switches its parts on one by
one (the plant's poses, then the readouts, the elite ghosts and the top-k traces) in
alternating windows, unpaced at the preset's K with adaptive K off, and prints the
replans per second of each. With a headless Chromium tab on the same cores (software
WebGL), what a part costs is mostly the browser's drawing of it.

    python docs/probes/page_drawing_parts.py [--preset P] [--window-s S] [--rounds N] [--compile-step] [--no-browser]
        [--render-hz HZ]
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import torch

import workbench.ui.app as page_module
from workbench.benches.ui import _browser_tab, _replans_per_s, _settle
from workbench.planning.sim_spec import SimSpec
from workbench.presets import load_preset
from workbench.ui.app import WorkbenchApp

# part -> (plant poses, readouts, ghosts, traces)
PARTS = {
    "nothing": (False, False, False, False),
    "poses": (True, False, False, False),
    "poses, readouts": (True, True, False, False),
    "poses, readouts, ghosts": (True, True, True, False),
    "poses, readouts, ghosts, traces": (True, True, True, True),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="presets/spot_box_push_cpu.json")
    parser.add_argument("--window-s", type=float, default=6.0, help="seconds per window")
    parser.add_argument("--rounds", type=int, default=4, help="windows per part, alternating")
    parser.add_argument("--compile-step", action="store_true", help="as serve --compile-step")
    parser.add_argument("--no-browser", action="store_true", help="the server's side alone")
    parser.add_argument("--render-hz", type=int, help="the page's redraws per second (default: serve's)")
    parser.add_argument("--port", type=int, default=8094)
    args = parser.parse_args()
    torch.set_num_threads(1)  # MuJoCo's pool owns the cores, as in the CLI
    app = WorkbenchApp(
        load_preset(Path(args.preset)),
        SimSpec(compile_step=args.compile_step),
        port=args.port,
        realtime=False,
        adaptive_samples=False,
        render_hz=args.render_hz,
        idle_without_clients=False,
    )
    readouts = app._readouts
    rates: dict[str, list[float]] = {part: [] for part in PARTS}
    app.start()
    try:
        with _browser_tab(app.url, not args.no_browser) as connected:
            _settle(app, 5.0)
            for _ in range(args.rounds):
                for part, drawn in PARTS.items():
                    draw_only(app, readouts, *drawn)
                    rates[part].append(_replans_per_s(app, args.window_s, []))
    finally:
        app.stop()
    print(f"browser tab: {connected}; replans/s at K={app.live.config.samples_per_tile}, unpaced, drawing:")
    for part, values in rates.items():
        print(f"  {part}: {statistics.fmean(values):.2f}")


def unchanged_page(response: object, redraws_per_s: int) -> object:
    """viser's answer to a page request as it is: no software tab's script in it."""
    return response


def first_measured(app: WorkbenchApp) -> None:
    """Serve the page as the first drawing measurements saw it, before the software tab's
    economies: no frame-cap script (so viser's own pixel ratio) and the traces joined at
    every planned step. Call it before the tab loads the page."""
    page_module.with_frame_cap = unchanged_page  # read by the app's page answer at each request
    app.trace_stride = 1


def draw_only(app: WorkbenchApp, readouts: object, poses: bool, shown: bool, ghosts: bool, traces: bool) -> None:
    """Switch the page's drawn parts on and off; `readouts` is the app's own readout callback."""
    app.render_enabled = poses
    app._readouts = readouts if shown else _no_readouts
    app.show_ghosts.value, app.show_rollouts.value = ghosts, traces


def _no_readouts(snapshot: object) -> None:
    """The status line, the cost plot and the mode readout left as they are."""


if __name__ == "__main__":
    main()
