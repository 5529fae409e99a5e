"""How fast the page's planner and plant run without the page: `LivePlanner` alone.

`bench ui` measures the page as `serve` runs it, with its web server, its scene updates
and (by default) a headless Chromium tab on the same cores. This runs the same two
threads (planner and paced executor) with no server and no browser, at a fixed K, so
the page's own share of the cores shows as the difference between the two.

    python docs/probes/live_planner_pace.py [--preset P] [--samples-per-tile K] [--seconds S] [--compile-step]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from costs.registry import cost_model
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from workbench.planning.live import LivePlanner
from workbench.planning.sim_spec import SimSpec
from workbench.presets import load_preset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="presets/spot_box_push_cpu.json")
    parser.add_argument("--samples-per-tile", type=int, default=8, help="K, fixed (adaptive K off)")
    parser.add_argument("--seconds", type=float, default=20.0, help="measured window")
    parser.add_argument("--compile-step", action="store_true", help="as serve --compile-step")
    args = parser.parse_args()
    torch.set_num_threads(1)  # MuJoCo's pool owns the cores, as in the CLI
    preset = load_preset(args.preset)
    config = preset.planner.model_copy(update={"samples_per_tile": args.samples_per_tile})
    live = LivePlanner(
        make_task(preset.task, preset.task_config),
        cost_model(preset.task, preset.weights),
        config,
        sim=SimSpec(compile_step=args.compile_step),
        adaptive_samples=False,
    )
    live.start()
    try:
        waited = time.perf_counter()
        while live.plans < 4:  # the first replans (and the compilation) are not timed
            if live.error or time.perf_counter() - waited > 300:
                raise SystemExit(f"no plans: {live.error or 'still compiling after 300 s'}")
            time.sleep(0.05)
        factors, last = [], None
        started, steps_before = time.perf_counter(), live.executed_steps
        while time.perf_counter() - started < args.seconds:
            snapshot = live.snapshot
            if snapshot is not None and snapshot is not last:
                factors.append(snapshot.real_time_factor)
                last = snapshot
            time.sleep(0.01)
        measured = (live.executed_steps - steps_before) * CONTROL_DT / (time.perf_counter() - started)
    finally:
        live.stop()
    print(
        f"K={args.samples_per_tile} compile_step={args.compile_step}: the planner could run at "
        f"{statistics.median(factors):.2f}x real time; plant measured {measured:.2f}x"
    )


if __name__ == "__main__":
    main()
