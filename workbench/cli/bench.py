"""`smpc2rl bench sim|plan|learner|agree|top-speed|ui|serve-load|serve-soak`: the measurements
behind docs/BENCHMARKS.md."""

from __future__ import annotations

import argparse
from pathlib import Path

from rl.config import TD3Config
from tasks.registry import TASKS
from tasks.scenes import SCENES
from tasks.sim import BACKENDS
from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.cli.planner_flags import add_planner_flags, add_rollout_flags, planner_config, sim_spec
from workbench.cli.serve import default_serve_preset
from workbench.planning.smpc import PlannerConfig
from workbench.ui.budget import MAX_CLIENTS

AGREE_PLANNER = PlannerConfig(samples_per_tile=32)  # the CPU presets' K: the check is of the physics


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser("bench", help="benchmarks (results go to docs/BENCHMARKS.md)")
    bench_sub = bench.add_subparsers(dest="bench", required=True)

    sim = bench_sub.add_parser("sim", help="physics steps/s per backend, scene and world count")
    sim.add_argument("--scenes", type=lambda s: s.split(","), default=list(SCENES))
    sim.add_argument("--backends", type=lambda s: s.split(","), default=["mujoco"])
    add_field_flag(sim, Options, "worlds", many=True, default=[1, 8, 64, 256])
    add_field_flag(sim, Options, "calls", default=50)
    add_field_flag(sim, Options, "substeps", default=2)
    sim.add_argument("--out", help="append JSON lines here")
    sim.set_defaults(run=cmd_bench_sim, allowed={"scenes": SCENES, "backends": BACKENDS})

    planning = bench_sub.add_parser("plan", help="interactive planning speed vs bare physics")
    planning.add_argument("--tasks", type=lambda s: s.split(","), default=["spot_box_push"])
    add_field_flag(planning, Options, "backend")
    add_field_flag(planning, Options, "replans", default=10)
    planning.add_argument(
        "--eager",
        action="store_true",
        help="no CUDA graph (or, on the CPU, compilation) of the control step: the baseline",
    )
    add_field_flag(planning, Options, "tiles", default=1, metavar="M", help="M: problems at once (collect: 64)")
    planning.add_argument("--record", action="store_true", help="keep the first N_e steps, as collect does")
    add_planner_flags(planning, from_preset=False)
    add_rollout_flags(planning)
    planning.add_argument("--out", help="append JSON lines here")
    planning.set_defaults(run=cmd_bench_plan, allowed={"tasks": TASKS})

    learning = bench_sub.add_parser("learner", help="TD3 gradient steps/s alone, per learner precision")
    learning.add_argument("--preset", type=Path, required=True, help="its task and training settings")
    add_field_flag(
        learning,
        TD3Config,
        "precision",
        flag="--precisions",
        dest="precisions",
        many=True,
        default=["fp32", "tf32", "bf16"],
        help="learner precisions to time, comma-separated, baseline first",
    )
    add_field_flag(learning, Options, "updates", default=50)
    add_field_flag(learning, TD3Config, "batch_size", default=None, help="N_b (default: the preset's)")
    learning.add_argument("--device", help="default: cuda when there is one")
    learning.add_argument(
        "--cuda-graph", action="store_true", help="time each precision again as captured CUDA graphs (CUDA only)"
    )
    learning.add_argument("--out", help="append JSON lines here")
    learning.set_defaults(run=cmd_bench_learner)

    agree = bench_sub.add_parser("agree", help="classic MuJoCo against MuJoCo Warp: same start, same actions")
    agree.add_argument(
        "--tasks", type=lambda s: s.split(","), default=["toy_push", "spot_reach"], help="comma-separated"
    )
    add_field_flag(agree, Options, "steps", default=100, help="control steps (50 Hz) per action sequence")
    add_field_flag(agree, Options, "seed")
    agree.add_argument("--device", help="warp's device (default: cuda when there is one, else cpu)")
    add_planner_flags(agree, from_preset=False, base=AGREE_PLANNER)
    agree.add_argument("--out", help="append JSON lines here")
    agree.set_defaults(run=cmd_bench_agree, allowed={"tasks": TASKS})

    page = bench_sub.add_parser("ui", help="replan rate of the workbench with and without rendering")
    page.add_argument("--preset", type=Path, help="default: what serve starts with")
    add_field_flag(page, Options, "backend")
    add_field_flag(page, Options, "seconds", default=20.0, help="per phase")
    page.add_argument("--port", type=int, default=8097)
    page.add_argument("--no-browser", action="store_true", help="no Chromium tab: the server's cost alone")
    page.add_argument("--keep-real-time", action="store_true", help="the page as served with serve's --keep-real-time")
    add_field_flag(page, Options, "render_hz", default=None, shown_default="serve's")
    add_rollout_flags(page, iterations=False)
    page.add_argument("--out", help="append JSON lines here")
    page.set_defaults(run=cmd_bench_ui)

    load = bench_sub.add_parser(
        "serve-load", help="the page on loopback under many tabs, connection churn and a slider flood"
    )
    load.add_argument(
        "--presets",
        type=lambda s: s.split(","),
        default=["toy_push_cpu", "spot_box_push_cpu"],
        help="comma-separated preset files or shipped preset names",
    )
    # The flood phase opens two tabs beside --clients, within the page's connection budget.
    load.add_argument("--clients", type=_within(1, MAX_CLIENTS - 2), default=20, help="tabs open at once")
    load.add_argument(
        "--cycles", type=_within(1, 10_000), default=1200, help="connect/disconnect cycles (bursts of --clients)"
    )
    load.add_argument(
        "--flood-per-s", type=_within(1, 10_000, float), default=1000.0, help="slider updates per second from one tab"
    )
    add_field_flag(load, Options, "seconds", default=20.0, help="per phase")
    load.add_argument("--out", help="append JSON lines here")
    load.set_defaults(run=cmd_bench_serve_load)

    speed = bench_sub.add_parser(
        "top-speed", help="how far the walking controller carries the robot at full command (a floor on task times)"
    )
    speed.add_argument("--task", choices=tuple(TASKS), default="spot_reach", help="its robot and start")
    add_field_flag(speed, Options, "seconds", default=4.0)
    speed.add_argument("--out", help="append JSON lines here")
    speed.set_defaults(run=cmd_bench_top_speed)

    soak = bench_sub.add_parser("serve-soak", help="the page for a while, one tab moving a slider every second")
    soak.add_argument("--preset", default="toy_push_cpu", help="a preset file or a shipped preset's name")
    add_field_flag(soak, Options, "seconds", default=600.0)
    soak.add_argument("--out", help="append JSON lines here")
    soak.set_defaults(run=cmd_bench_serve_soak)


def _within(low: float, high: float, kind: type = int):
    """An argparse type: a number of `kind` in [low, high], else an error naming the range."""

    def parse(text: str):
        value = kind(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{text} is not in [{low}, {high}]")
        return value

    return parse


def cmd_bench_top_speed(args: argparse.Namespace) -> int:
    from workbench.benches.top_speed import bench_top_speed

    bench_top_speed(args.task, args.seconds, args.out)
    return 0


def cmd_bench_sim(args: argparse.Namespace) -> int:
    from workbench.benches import sim as bench_sim

    bench_sim.run(
        scenes=args.scenes,
        backends=args.backends,
        worlds=args.worlds,
        calls=args.calls,
        nsubsteps=args.substeps,
        out=args.out,
    )
    return 0


def cmd_bench_plan(args: argparse.Namespace) -> int:
    from workbench.benches.plan import bench_plan

    if args.eager and args.compile_step:
        raise ValueError("--eager is the baseline --compile-step is measured against: give one of them")
    for task in args.tasks:
        config = planner_config(args, PlannerConfig())
        bench_plan(task, sim_spec(args), config, args.replans, args.out, not args.eager, args.tiles, args.record)
    return 0


def cmd_bench_learner(args: argparse.Namespace) -> int:
    from workbench.benches.learner import bench_learner
    from workbench.presets import load_preset

    preset = load_preset(args.preset)
    bench_learner(preset, args.precisions, args.updates, args.out, args.batch_size, args.device, args.cuda_graph)
    return 0


def cmd_bench_agree(args: argparse.Namespace) -> int:
    from workbench.benches.agree import bench_agree

    for task in args.tasks:
        config = planner_config(args, AGREE_PLANNER)
        bench_agree(task, args.steps, args.seed, config, args.device, args.out)
    return 0


def cmd_bench_ui(args: argparse.Namespace) -> int:
    from workbench.benches.ui import bench_ui

    preset = args.preset or default_serve_preset(None, args.backend)
    bench_ui(
        preset,
        sim_spec(args),
        args.seconds,
        args.port,
        args.out,
        not args.no_browser,
        args.keep_real_time,
        args.render_hz,
    )
    return 0


def cmd_bench_serve_load(args: argparse.Namespace) -> int:
    from workbench.benches.serve_load import bench_serve_load
    from workbench.presets import find_preset

    presets = [find_preset(name) for name in args.presets]
    bench_serve_load(presets, args.clients, args.cycles, args.flood_per_s, args.seconds, args.out)
    return 0


def cmd_bench_serve_soak(args: argparse.Namespace) -> int:
    from workbench.benches.serve_load import bench_serve_soak
    from workbench.presets import find_preset

    bench_serve_soak(find_preset(args.preset), args.seconds, args.out)
    return 0
