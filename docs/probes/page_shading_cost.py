"""Whether the browser tab's drawing cost is its shading and pixels: replans per second with
the scene's image-based lighting off and on, in alternating windows.

With a headless Chromium tab on the same cores (software WebGL), a moving plant costs the
planner about a third of its replans. If that were per-pixel work, switching the
environment map off (`configure_environment_map(None)`) or opening the page at half the
canvas's pixel ratio (`--pixel-ratio 0.5`, viser's `fixedDpr` URL parameter) would win
much of it back. Unpaced at the preset's K, adaptive K off. The page is served as it was
when this was measured: without the software tab's script (`workbench.ui.frame_cap`, which
since holds a software-drawing canvas at half the pixel ratio) and with the traces joined at
every planned step.

    python docs/probes/page_shading_cost.py [--preset P] [--pixel-ratio R] [--rounds N] [--window-s S]
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import torch
from page_drawing_parts import first_measured

from workbench.benches.ui import _browser_tab, _replans_per_s, _settle
from workbench.planning.sim_spec import SimSpec
from workbench.presets import load_preset
from workbench.ui.app import WorkbenchApp

LIGHTING = {"environment map": "city", "no environment map": None}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="presets/spot_box_push_cpu.json")
    parser.add_argument("--pixel-ratio", type=float, help="the canvas's fixed pixel ratio (default: the browser's)")
    parser.add_argument("--window-s", type=float, default=6.0, help="seconds per window")
    parser.add_argument("--rounds", type=int, default=4, help="windows per setting, alternating")
    parser.add_argument("--port", type=int, default=8095)
    args = parser.parse_args()
    torch.set_num_threads(1)  # MuJoCo's pool owns the cores, as in the CLI
    app = WorkbenchApp(
        load_preset(Path(args.preset)),
        SimSpec(),
        port=args.port,
        realtime=False,
        adaptive_samples=False,
        idle_without_clients=False,
    )
    first_measured(app)
    rates: dict[str, list[float]] = {name: [] for name in LIGHTING}
    app.start()
    url = app.url if args.pixel_ratio is None else f"{app.url}?fixedDpr={args.pixel_ratio}"
    try:
        with _browser_tab(url, True) as connected:
            if not connected:
                raise SystemExit("needs Playwright and Chromium (the dev extra; Debian's chromium)")
            _settle(app, 5.0)
            for _ in range(args.rounds):
                for name, hdri in LIGHTING.items():
                    app.server.scene.configure_environment_map(hdri)
                    rates[name].append(_replans_per_s(app, args.window_s, []))
    finally:
        app.stop()
    ratio = args.pixel_ratio or "the browser's"
    k = app.live.config.samples_per_tile
    print(f"replans/s at K={k}, unpaced, {app.render_hz} Hz redraws, pixel ratio {ratio}:")
    for name, values in rates.items():
        print(f"  {name}: {statistics.fmean(values):.2f} (windows: {', '.join(f'{v:.2f}' for v in values)})")


if __name__ == "__main__":
    main()
