"""`smpc2rl plan`: closed-loop SMPC episodes on a plant, summarised as JSON."""

from __future__ import annotations

import argparse
from datetime import UTC, datetime
from pathlib import Path

from tasks.registry import TASKS
from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.cli.output import emit
from workbench.cli.planner_flags import add_planner_flags, add_rollout_flags, planner_config, sim_spec
from workbench.cli.ranges import add_range_flags, task_config_changes
from workbench.planning.smpc import PlannerConfig
from workbench.presets import InvalidPreset, load_preset


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    plan = subparsers.add_parser("plan", help="closed-loop SMPC episodes on a plant; success rate and timing")
    plan.add_argument("--task", choices=list(TASKS))
    plan.add_argument("--preset", type=Path, help="a preset JSON (task, weights, planner settings)")
    add_field_flag(plan, Options, "backend")
    add_field_flag(plan, Options, "episodes", default=10)
    add_field_flag(plan, Options, "tiles", default=1, metavar="M", deprecated=("--parallel",))
    add_field_flag(plan, Options, "seed")
    plan.add_argument("--out", help="write the summary JSON here")
    add_field_flag(
        plan, Options, "max_wall_s", help="stop after this many seconds; running episodes count as unfinished"
    )
    add_range_flags(plan)
    add_planner_flags(plan, from_preset=True)
    add_rollout_flags(plan)
    plan.set_defaults(run=cmd_plan)


def cmd_plan(args: argparse.Namespace) -> int:
    from costs.registry import cost_model
    from tasks import episode_starts
    from tasks.ranges import merged, widened
    from tasks.registry import make_task
    from workbench.benches.sim import device_name
    from workbench.planning.loop import PlanningLoop
    from workbench.planning.sim_spec import sample_world_physics

    if args.preset:
        preset = load_preset(args.preset)
        task_name, task_config, weights, base = preset.task, preset.task_config, preset.weights, preset.planner
        if args.task and args.task != task_name:
            raise InvalidPreset(f"--task {args.task} contradicts the preset's task {task_name}")
    elif args.task:
        task_name, task_config, weights, base = args.task, {}, {}, PlannerConfig()
    else:
        raise InvalidPreset("give --task or --preset")
    config = planner_config(args, base)
    task = make_task(task_name, merged(task_config, task_config_changes(args)))
    if args.widen_ranges != 1.0:
        task = make_task(task_name, widened(task.config, args.widen_ranges))
    sim = sim_spec(args)
    loop = PlanningLoop(task, cost_model(task_name, weights), config, sim, args.tiles, args.seed)
    starts = episode_starts.draw(task, args.episodes, args.seed)  # those `eval --seed` runs too
    stats = loop.run(args.episodes, max_wall_s=args.max_wall_s, starts=starts)
    summary = {
        "task": task_name,
        "task_config": task.config.model_dump(mode="json"),
        "seed": args.seed,
        "backend": args.backend,
        "device": device_name(args.backend, loop.plant.device),
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
        "tiles": args.tiles,
        "parallel": args.tiles,  # the old name of "tiles", deprecated (docs/CLI.md)
        "samples_per_tile": config.samples_per_tile,
        **sample_world_physics(loop.rollouts.model, loop.rollouts.physics_substeps),
        **sim.execution(),
        **stats.summary(),
    }
    emit(summary, args.out)
    return 0
