"""The `smpc2rl` command: one entry point, one subcommand per job.

Subcommands validate their flags at this boundary and pass plain values down. Jobs
the web UI will launch in the background are these same subcommands.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import torch
from pydantic import ValidationError

from rl.dataset import DatasetError
from tasks import assets
from tasks.files import write_atomic
from tasks.registry import TASKS
from tasks.scenes import SCENES
from tasks.sim import BACKENDS
from workbench.cli import ablate
from workbench.cli.tune import add_tune_parser
from workbench.collection.collect import CollectSettings
from workbench.pipeline.budgets import BUDGETS
from workbench.planning.smpc import PlannerConfig
from workbench.presets import InvalidPreset, describe_errors, load_preset


def _positive_ints(text: str) -> list[int]:
    try:
        values = [int(part) for part in text.split(",") if part]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of integers") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: every value must be >= 1")
    return values


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text}: must be >= 1")
    return value


def _seconds(text: str) -> float:
    value = float(text)
    if not 0 < value <= 3600:
        raise argparse.ArgumentTypeError(f"{text}: must lie in (0, 3600] seconds")
    return value


def _wall_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not 0 < value <= 7 * 86400:
        raise argparse.ArgumentTypeError(f"{text}: must lie in (0, 604800] seconds")
    return value


def cmd_assets(args: argparse.Namespace) -> int:
    names = args.packs or list(assets.PACKS)
    for name in names:
        if args.action == "fetch":
            root = assets.fetch(name, wheel_dir=args.wheel_dir, force=args.force)
            print(f"{assets.PACKS[name].requirement}: ok ({root})")
        else:
            root = assets.verify(name)
            print(f"{assets.PACKS[name].requirement}: verified ({root})")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from workbench.pipeline.demo import run_demo

    run_demo(scene=args.scene, backend=args.backend, seconds=args.seconds)
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from workbench.ui.app import serve

    preset = args.preset or _default_serve_preset(args.task, args.backend)
    serve(preset, args.backend, args.host, args.port, args.seconds, args.rollout_substeps, args.adaptive_samples)
    return 0


def _default_serve_preset(task: str | None, backend: str) -> Path:
    """The task's CPU preset on the CPU backend where there is one (K small enough to plan
    at real time on a laptop), else its default (the paper's K=256)."""
    from workbench.presets import shipped_presets_folder

    shipped = shipped_presets_folder()
    task = task or "spot_box_push"
    cpu = shipped / f"{task}_cpu.json"
    return cpu if backend == "mujoco" and cpu.exists() else shipped / f"{task}_default.json"


def cmd_bench_ui(args: argparse.Namespace) -> int:
    from workbench.benches.ui import bench_ui

    preset = args.preset or _default_serve_preset(None, args.backend)
    bench_ui(preset, args.backend, args.seconds, args.port, args.out, browser=not args.no_browser)
    return 0


def cmd_sim2sim(args: argparse.Namespace) -> int:
    from deploy.sim2sim import Disturbances, sim2sim

    disturbances = Disturbances(args.position_noise, args.velocity_noise, args.latency)
    summary = sim2sim(args.policy, args.episodes, disturbances, args.seed)
    _emit(summary, args.out)
    if args.min_success is not None and summary["success_rate"] < args.min_success:
        print(f"sim2sim: success {summary['success_rate']:.0%} is below --min-success {args.min_success:.0%}")
        return 1
    return 0


def cmd_run_preset(args: argparse.Namespace) -> int:
    from workbench.pipeline.run_preset import run_preset

    preset = load_preset(args.preset)
    out = args.out or Path("runs") / f"preset-{preset.name}-{preset.content_hash}"
    _, verdicts = run_preset(preset, args.budget, out, args.backend, args.train_wall_s, args.samples, args.train_steps)
    print(f"report: {out / 'report.md'}")
    for verdict in verdicts:
        state = "pass" if verdict.passed else "MISSED"
        print(f"  {verdict.name}: required {verdict.required}, measured {verdict.measured}: {state}")
    missed = [v.name for v in verdicts if not v.passed]
    if missed:
        print(f"run-preset: thresholds missed: {', '.join(missed)}", file=sys.stderr)
        return 1
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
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


def _rollout_substeps_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--rollout-substeps",
        type=_positive_int,
        help="physics steps per control step in the sample worlds only (timestep 0.02 s / N; default the robot's)",
    )


def _rollout_physics_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--rollout-iterations", type=_positive_int, help="cap the solver's iterations in the sample worlds only"
    )
    _rollout_substeps_flag(parser)


def _planner_config(args: argparse.Namespace, base: PlannerConfig) -> PlannerConfig:
    overrides = {
        name: getattr(args, name)
        for name in ("samples_per_tile", "horizon_steps", "execution_steps", "optimizer")
        if getattr(args, name, None) is not None
    }
    return PlannerConfig(**{**base.model_dump(), **overrides})


def cmd_plan(args: argparse.Namespace) -> int:
    from costs.registry import cost_model
    from tasks.registry import make_task
    from workbench.benches.sim import device_name
    from workbench.planning.loop import PlanningLoop

    if args.preset:
        preset = load_preset(args.preset)
        task_name, task_config, weights, base = preset.task, preset.task_config, preset.weights, preset.planner
        if args.task and args.task != task_name:
            raise InvalidPreset(f"--task {args.task} contradicts the preset's task {task_name}")
    elif args.task:
        task_name, task_config, weights, base = args.task, {}, {}, PlannerConfig()
    else:
        raise InvalidPreset("give --task or --preset")
    config = _planner_config(args, base)
    loop = PlanningLoop(
        make_task(task_name, task_config),
        cost_model(task_name, weights),
        config,
        args.backend,
        args.parallel,
        args.seed,
        rollout_solver_iterations=args.rollout_iterations,
        rollout_substeps=args.rollout_substeps,
    )
    stats = loop.run(args.episodes, max_wall_s=args.max_wall_s)
    summary = {
        "task": task_name,
        "backend": args.backend,
        "device": device_name(args.backend, loop.plant.device),
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
        "parallel": args.parallel,
        "samples_per_tile": config.samples_per_tile,
        "rollout_solver_iterations": loop.rollouts.model.opt.iterations,
        "rollout_substeps": loop.rollouts.physics_substeps,
        **stats.summary(),
    }
    _emit(summary, args.out)
    return 0


def _emit(summary: dict, out: str | None) -> None:
    """Print a command's summary and, with --out, write it there atomically."""
    text = json.dumps(summary, indent=1)
    print(text)
    if out:
        write_atomic(Path(out), text + "\n")


def cmd_collect(args: argparse.Namespace) -> int:
    from workbench.collection.collect import collect

    preset = load_preset(args.preset)
    out = args.out or Path("runs") / f"dataset-{preset.name}-{preset.content_hash}"
    settings = CollectSettings(
        samples=args.samples,
        tiles=args.tiles,
        backend=args.backend,
        seed=args.seed,
        shard_samples=args.shard_samples,
        first_episode_id=args.first_episode_id,
        max_episodes_without_success=args.max_episodes_without_success,
    )
    workers, devices = args.workers, args.devices.split(",") if args.devices else None
    if args.gpus is not None:
        from workbench.collection.parallel import gpu_devices

        if args.backend != "warp":
            raise ValueError(f"--gpus {args.gpus} collects on CUDA: it needs --backend warp, not {args.backend}")
        devices = gpu_devices(args.gpus, torch.cuda.device_count())
        workers = len(devices)
    if workers > 1:
        from workbench.collection.parallel import collect_parallel

        manifest = collect_parallel(args.preset, settings, out, workers, devices)
    else:
        manifest = collect(preset, settings, out)
    print(json.dumps({"dataset": str(out), "samples": manifest.samples, **manifest.statistics.summary()}, indent=1))
    return 0


def cmd_dataset_info(args: argparse.Namespace) -> int:
    from rl.dataset import load_manifest, read_dataset

    manifest = load_manifest(args.dataset)
    read_dataset(args.dataset)  # verifies every shard
    info = {
        "task": manifest.task,
        "preset": f"{manifest.preset_name} ({manifest.preset_hash})",
        "samples": manifest.samples,
        "episodes": manifest.episodes,
        "shards": len(manifest.shards),
        "code_version": manifest.code_version,
        **manifest.statistics.summary(),
    }
    print(json.dumps(info, indent=1))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from workbench.collection.export import export_dataset

    path = export_dataset(args.dataset, args.to, args.out, force=args.force)
    print(f"wrote {path}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """Also the entry of every rank under torchrun (`torchrun --nproc-per-node N -m
    workbench.cli train ...`): each rank steps --num-envs environments of its own."""
    from rl.distributed import from_torchrun
    from workbench.pipeline.training import train_preset

    preset = load_preset(args.preset)
    out = args.out or Path("runs") / f"train-{preset.name}-{preset.content_hash}"
    overrides = {"num_envs": args.num_envs, "batch_size": args.batch_size}
    if args.no_expert:
        overrides["expert_mixing"] = False
    group, device = from_torchrun()
    metrics = train_preset(
        preset, args.dataset, out, args.steps, args.backend, args.seed, args.max_wall_s, group, device, **overrides
    )
    if group.leader:
        print(json.dumps({"run": str(out), "learners": group.world_size, **metrics}, indent=1))
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from rl.run import evaluate_checkpoint

    result = evaluate_checkpoint(args.checkpoint, args.episodes, args.backend, args.seed, args.episodes_out)
    print(json.dumps(result, indent=1))
    return 0


def cmd_export_policy(args: argparse.Namespace) -> int:
    from deploy.export import export_policy

    print(f"wrote {export_policy(args.checkpoint, args.to, args.out)} (+ .json metadata)")
    return 0


def cmd_bench_plan(args: argparse.Namespace) -> int:
    from workbench.benches.plan import bench_plan

    for task in args.tasks:
        config = _planner_config(args, PlannerConfig())
        bench_plan(
            task,
            args.backend,
            config,
            args.replans,
            args.out,
            not args.eager,
            args.rollout_iterations,
            args.rollout_substeps,
            args.tiles,
            args.record,
        )
    return 0


def cmd_bench_learner(args: argparse.Namespace) -> int:
    from workbench.benches.learner import bench_learner

    preset = load_preset(args.preset)
    bench_learner(preset, args.precisions, args.updates, args.out, args.batch_size, args.device, args.cuda_graph)
    return 0


def _precisions(text: str) -> list[str]:
    from typing import get_args

    from rl.precision import Precision

    names = text.split(",")
    allowed = get_args(Precision)
    for name in names:
        if name not in allowed:
            raise argparse.ArgumentTypeError(f"{name!r} is not one of {', '.join(allowed)}")
    return names


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="smpc2rl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    pack = sub.add_parser("assets", help="fetch or verify the pinned robot asset packs")
    pack.add_argument("action", choices=("fetch", "verify"))
    pack.add_argument("packs", nargs="*", help=f"default: all of {', '.join(assets.PACKS)}")
    pack.add_argument("--force", action="store_true", help="fetch again even if cached")
    pack.add_argument("--wheel-dir", type=Path, help="take wheels from this folder instead of pip")
    pack.set_defaults(run=cmd_assets)

    serving = sub.add_parser("serve", help="the workbench web page: live SMPC tuning, presets, jobs")
    serving.add_argument("--task", choices=list(TASKS), help="default: spot_box_push")
    serving.add_argument("--preset", type=Path, help="start from this preset (its task)")
    serving.add_argument("--backend", choices=BACKENDS, default="mujoco")
    serving.add_argument("--host", default="127.0.0.1")
    serving.add_argument("--port", type=int, default=8080)
    serving.add_argument("--seconds", type=_seconds, help="stop after this long (smoke runs)")
    serving.add_argument(
        "--adaptive-samples",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="lower K while a replan is slower than real time (default: on for mujoco, off for warp)",
    )
    _rollout_substeps_flag(serving)
    serving.set_defaults(run=cmd_serve)

    demo = sub.add_parser("demo", help="headless run: Spot walks ahead in a scene; prints what it did")
    demo.add_argument("--scene", choices=list(SCENES), default="spot_box")
    demo.add_argument("--backend", choices=BACKENDS, default="mujoco")
    demo.add_argument("--seconds", type=_seconds, default=8.0)
    demo.set_defaults(run=cmd_demo)

    bench = sub.add_parser("bench", help="benchmarks (results go to docs/BENCHMARKS.md)")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    sim = bench_sub.add_parser("sim", help="physics steps/s per backend, scene and world count")
    sim.add_argument("--scenes", type=lambda s: s.split(","), default=list(SCENES))
    sim.add_argument("--backends", type=lambda s: s.split(","), default=["mujoco"])
    sim.add_argument("--worlds", type=_positive_ints, default=[1, 8, 64, 256])
    sim.add_argument("--calls", type=_positive_int, default=50, help="timed step() calls")
    sim.add_argument("--substeps", type=_positive_int, default=2, help="physics steps per call")
    sim.add_argument("--out", help="append JSON lines here")
    sim.set_defaults(run=cmd_bench)

    bench_planning = bench_sub.add_parser("plan", help="interactive planning speed vs bare physics")
    bench_planning.add_argument("--tasks", type=lambda s: s.split(","), default=["spot_box_push"])
    bench_planning.add_argument("--backend", choices=BACKENDS, default="mujoco")
    bench_planning.add_argument("--replans", type=_positive_int, default=10)
    bench_planning.add_argument("--eager", action="store_true", help="no CUDA graph of the control step (baseline)")
    bench_planning.add_argument("--tiles", type=_positive_int, default=1, help="M problems at once (collect: 64)")
    bench_planning.add_argument("--record", action="store_true", help="keep the first N_e steps, as collect does")
    _planner_flags(bench_planning)
    _rollout_physics_flags(bench_planning)
    bench_planning.add_argument("--out", help="append JSON lines here")
    bench_planning.set_defaults(run=cmd_bench_plan)

    bench_learning = bench_sub.add_parser("learner", help="TD3 gradient steps/s alone, per learner precision")
    bench_learning.add_argument("--preset", type=Path, required=True, help="its task and training settings")
    bench_learning.add_argument(
        "--precisions", type=_precisions, default=["fp32", "tf32", "bf16"], help="comma-separated, baseline first"
    )
    bench_learning.add_argument("--updates", type=_positive_int, default=50, help="timed updates per precision")
    bench_learning.add_argument("--batch-size", type=_positive_int, help="default: the preset's")
    bench_learning.add_argument("--device", help="default: cuda when there is one")
    bench_learning.add_argument(
        "--cuda-graph", action="store_true", help="time each precision again as captured CUDA graphs (CUDA only)"
    )
    bench_learning.add_argument("--out", help="append JSON lines here")
    bench_learning.set_defaults(run=cmd_bench_learner)

    bench_page = bench_sub.add_parser("ui", help="replan rate of the workbench with and without rendering")
    bench_page.add_argument("--preset", type=Path, help="default: what serve starts with")
    bench_page.add_argument("--backend", choices=BACKENDS, default="mujoco")
    bench_page.add_argument("--seconds", type=_seconds, default=20.0, help="per phase")
    bench_page.add_argument("--port", type=int, default=8097)
    bench_page.add_argument("--no-browser", action="store_true", help="no Chromium tab: the server's cost alone")
    bench_page.add_argument("--out", help="append JSON lines here")
    bench_page.set_defaults(run=cmd_bench_ui)

    plan = sub.add_parser("plan", help="closed-loop SMPC episodes on a plant; success rate and timing")
    plan.add_argument("--task", choices=list(TASKS))
    plan.add_argument("--preset", type=Path, help="a preset JSON (task, weights, planner settings)")
    plan.add_argument("--backend", choices=BACKENDS, default="mujoco")
    plan.add_argument("--episodes", type=_positive_int, default=10)
    plan.add_argument("--parallel", type=_positive_int, default=1, help="episodes planned side by side")
    plan.add_argument("--seed", type=int, default=0)
    plan.add_argument("--out", help="write the summary JSON here")
    plan.add_argument(
        "--max-wall-s", type=_wall_seconds, help="stop after this many seconds; running episodes count as unfinished"
    )
    _planner_flags(plan)
    _rollout_physics_flags(plan)
    plan.set_defaults(run=cmd_plan)

    collect = sub.add_parser("collect", help="tiled SMPC expert collection into a dataset folder")
    collect.add_argument("--preset", type=Path, required=True)
    collect.add_argument("--samples", type=_positive_int, required=True, help="stop once this many are stored")
    collect.add_argument("--tiles", type=_positive_int, default=8, help="M: episodes collected side by side")
    collect.add_argument("--backend", choices=BACKENDS, default="mujoco")
    collect.add_argument("--seed", type=int, default=0)
    collect.add_argument("--shard-samples", type=_positive_int, default=20_000)
    collect.add_argument("--workers", type=_positive_int, default=1, help="processes (one per GPU), one dataset")
    collect.add_argument("--devices", help="with --workers: one CUDA device per worker, e.g. cuda:0,cuda:1")
    collect.add_argument("--gpus", help="'all' or N: one worker per GPU (sets --workers and --devices)")
    collect.add_argument("--first-episode-id", type=int, default=0, help=argparse.SUPPRESS)
    collect.add_argument(
        "--max-episodes-without-success",
        type=_positive_int,
        default=CollectSettings.max_episodes_without_success,
        help="stop when the teacher finishes this many episodes in a row without a success",
    )
    collect.add_argument("--out", type=Path, help="dataset folder (resumed if it exists)")
    collect.set_defaults(run=cmd_collect)

    training = sub.add_parser("train", help="sparse-reward TD3 with the SMPC dataset mixed in (resumable)")
    training.add_argument("--preset", type=Path, required=True)
    training.add_argument("--dataset", type=Path, help="expert dataset folder (omit or --no-expert: none)")
    training.add_argument("--steps", type=_positive_int, required=True, help="train up to this many env steps")
    training.add_argument("--out", type=Path, help="run folder (resumed if it has a checkpoint)")
    training.add_argument("--backend", choices=BACKENDS, default="mujoco")
    training.add_argument("--seed", type=int, default=0)
    training.add_argument("--num-envs", type=_positive_int)
    training.add_argument("--batch-size", type=_positive_int)
    training.add_argument("--no-expert", action="store_true", help="ablation: no expert mixing")
    training.add_argument(
        "--max-wall-s", type=_wall_seconds, help="stop (checkpointed) after this many seconds; rerun to resume"
    )
    training.set_defaults(run=cmd_train)

    evaluation = sub.add_parser("eval", help="evaluate a checkpoint without exploration noise")
    evaluation.add_argument("--checkpoint", type=Path, required=True)
    evaluation.add_argument("--episodes", type=_positive_int, default=100)
    evaluation.add_argument("--backend", choices=BACKENDS, default="mujoco")
    evaluation.add_argument("--seed", type=int, default=100)
    evaluation.add_argument(
        "--episodes-out", type=Path, help="write one JSON line per episode here (closest approach, stalls, contacts)"
    )
    evaluation.set_defaults(run=cmd_eval)

    policy = sub.add_parser("export-policy", help="the trained actor as ONNX or TorchScript, with metadata")
    policy.add_argument("checkpoint", type=Path)
    policy.add_argument("--to", choices=("onnx", "torchscript"), required=True)
    policy.add_argument("--out", type=Path)
    policy.set_defaults(run=cmd_export_policy)

    preset_run = sub.add_parser("run-preset", help="preset -> teacher, dataset, TD3, eval, export, sim2sim, report")
    preset_run.add_argument("preset", type=Path)
    preset_run.add_argument("--budget", choices=tuple(BUDGETS), default="small")
    preset_run.add_argument(
        "--train-wall-s",
        type=_wall_seconds,
        help="end this call's training after so many seconds and report on the checkpoint; rerun to resume",
    )
    preset_run.add_argument(
        "--samples", type=_positive_int, help="expert samples to collect instead of the budget's (size ablations)"
    )
    preset_run.add_argument(
        "--train-steps",
        type=_positive_int,
        help="environment steps to train instead of the budget's; more than a finished run trains it on",
    )
    preset_run.add_argument("--backend", choices=BACKENDS, default="mujoco")
    preset_run.add_argument("--out", type=Path, help="run folder (default: runs/preset-<name>-<hash>; reruns resume)")
    preset_run.set_defaults(run=cmd_run_preset)

    deploy = sub.add_parser("deploy", help="deployment checks of an exported policy")
    deploy_sub = deploy.add_subparsers(dest="deploy_command", required=True)
    check = deploy_sub.add_parser("sim2sim", help="the exported policy through the runtime on classic MuJoCo")
    check.add_argument("--policy", type=Path, required=True, help="an exported .onnx or .ts.pt (with its .json)")
    check.add_argument("--episodes", type=_positive_int, default=50)
    check.add_argument("--position-noise", type=float, default=0.005, help="std on qpos (m, rad)")
    check.add_argument("--velocity-noise", type=float, default=0.05, help="std on qvel")
    check.add_argument("--latency", type=int, default=1, help="control cycles of state latency (0-4)")
    check.add_argument("--seed", type=int, default=1000)
    check.add_argument("--min-success", type=float, help="exit 1 below this success rate")
    check.add_argument("--out", help="write the summary JSON here")
    check.set_defaults(run=cmd_sim2sim)

    info = sub.add_parser("dataset-info", help="teacher success, completion times and contact modes of a dataset")
    info.add_argument("dataset", type=Path)
    info.set_defaults(run=cmd_dataset_info)

    export = sub.add_parser("export", help="export a dataset to npz, hdf5, minari or a Rerun recording")
    export.add_argument("dataset", type=Path)
    export.add_argument("--to", choices=("npz", "hdf5", "minari", "rerun"), required=True)
    export.add_argument("--out", type=Path, help="output path (default: next to the dataset)")
    export.add_argument("--force", action="store_true", help="replace an existing export at that path")
    export.set_defaults(run=cmd_export)

    add_tune_parser(sub)
    ablate.add_parser(sub)
    return parser


def _planner_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--samples", dest="samples_per_tile", type=_positive_int, help="K (default: preset or 256)")
    parser.add_argument("--horizon", dest="horizon_steps", type=_positive_int, help="T")
    parser.add_argument("--execute", dest="execution_steps", type=_positive_int, help="N_e")
    parser.add_argument("--optimizer", choices=("ps", "cem", "mppi"))


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # MuJoCo's thread pool steps the worlds on every core; torch's own pool would spin on
    # the same cores between its (small, batched) ops and halve physics throughput.
    torch.set_num_threads(1)
    checks = {
        ("bench", "sim"): (("scenes", SCENES), ("backends", BACKENDS)),
        ("bench", "plan"): (("tasks", TASKS),),
        ("assets", None): (("packs", assets.PACKS),),
    }
    for field, allowed in checks.get((args.command, getattr(args, "bench", None)), ()):
        bad = [value for value in getattr(args, field) if value not in allowed]
        if bad:
            parser.error(f"{field}: {bad} not in {', '.join(allowed)}")
    started = time.perf_counter()
    try:
        code = args.run(args)
    except ValidationError as error:
        print(f"error: {describe_errors(error)}", file=sys.stderr)
        return 2
    except (assets.AssetError, InvalidPreset, ValueError, DatasetError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)  # an OSError names its file
        return 2
    if args.command != "assets":
        print(f"done in {time.perf_counter() - started:.1f} s", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
