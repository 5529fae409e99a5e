"""`smpc2rl serve` (the workbench page) and `smpc2rl demo` (a headless walk)."""

from __future__ import annotations

import argparse
import socket
import sys
import time
from pathlib import Path

from tasks.registry import TASKS
from tasks.scenes import SCENES
from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.cli.planner_flags import add_rollout_flags, sim_spec
from workbench.planning.sim_spec import SimSpec
from workbench.ui.redraw import DEFAULT_RENDER_HZ


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    serving = subparsers.add_parser("serve", help="the workbench web page: live SMPC tuning, presets, jobs")
    serving.add_argument("--task", choices=list(TASKS), help="default: spot_box_push")
    serving.add_argument("--preset", type=Path, help="start from this preset (its task)")
    add_field_flag(serving, Options, "backend")
    serving.add_argument("--host", default="127.0.0.1")
    serving.add_argument("--port", type=int, default=8080)
    add_field_flag(serving, Options, "seconds", help="stop after this long (smoke runs)")
    serving.add_argument(
        "--adaptive-samples",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="lower K while a replan is slower than real time (default: on for mujoco, off for warp)",
    )
    serving.add_argument(
        "--keep-real-time",
        action="store_true",
        help="the plant waits only for a replan longer than half a horizon: plans run for more of their "
        "steps (a worse teacher)",
    )
    every_default = ", ".join(f"{hz} with {backend}" for backend, hz in DEFAULT_RENDER_HZ.items())
    add_field_flag(serving, Options, "render_hz", default=None, shown_default=every_default)
    add_rollout_flags(serving, iterations=False)
    serving.set_defaults(run=cmd_serve)

    demo = subparsers.add_parser("demo", help="headless run: Spot walks ahead in a scene; prints what it did")
    demo.add_argument("--scene", choices=list(SCENES), default="spot_box")
    add_field_flag(demo, Options, "backend")
    add_field_flag(demo, Options, "seconds", default=8.0)
    demo.set_defaults(run=cmd_demo)


def cmd_serve(args: argparse.Namespace) -> int:
    preset = args.preset or default_serve_preset(args.task, args.backend)
    serve(
        preset,
        sim_spec(args),
        args.host,
        args.port,
        args.seconds,
        args.adaptive_samples,
        args.keep_real_time,
        args.render_hz,
    )
    return 0


def serve(
    preset_path: Path,
    sim: SimSpec,
    host: str,
    port: int,
    seconds: float | None = None,
    adaptive_samples: bool | None = None,
    keep_real_time: bool = False,
    render_hz: int | None = None,
) -> None:
    """Run the page until interrupted (or for `seconds`, for smoke runs). Its address goes
    to stdout: it carries the launch's access token, and scripts read it there."""
    from workbench.presets import load_preset
    from workbench.ui.access import ANY_INTERFACE
    from workbench.ui.app import WorkbenchApp

    app = WorkbenchApp(
        load_preset(preset_path),
        sim,
        host,
        port,
        adaptive_samples=adaptive_samples,
        keep_real_time=keep_real_time,
        render_hz=render_hz,
    )
    app.start()
    if app.port != port:
        print(f"smpc2rl workbench: port {port} is not available; serving on port {app.port} instead", flush=True)
    print(
        f"smpc2rl workbench: {app.url}  ({app.preset.name} on {sim.backend}; Ctrl+C stops)\n"
        "  open this address: it carries this launch's access token, without which the page is refused",
        flush=True,
    )
    if host in ANY_INTERFACE:
        print(
            f"  from another machine: {app.address_for(socket.gethostname())}\n"
            "  (listening on every interface, the token is the only lock: an SSH port forward to a loopback "
            "page is safer)",
            flush=True,
        )
    try:
        deadline = time.monotonic() + seconds if seconds else None
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
        print(f"smpc2rl workbench: {app.live.plans} replans, {app.live.episode} episodes restarted", flush=True)
        if app.live.error:
            print(app.live.error, file=sys.stderr, flush=True)


def default_serve_preset(task: str | None, backend: str) -> Path:
    """The task's CPU preset on the CPU backend where there is one (K small enough to plan
    at real time on a laptop), else its default (the paper's K=256)."""
    from workbench.presets import shipped_presets_folder

    shipped = shipped_presets_folder()
    task = task or "spot_box_push"
    cpu = shipped / f"{task}_cpu.json"
    return cpu if backend == "mujoco" and cpu.exists() else shipped / f"{task}_default.json"


def cmd_demo(args: argparse.Namespace) -> int:
    from workbench.pipeline.demo import run_demo

    run_demo(scene=args.scene, backend=args.backend, seconds=args.seconds)
    return 0
