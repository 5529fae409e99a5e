"""`smpc2rl train` (TD3 with the expert data), `eval` (a checkpoint) and `export-policy`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rl.config import TD3Config
from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.cli.ranges import add_range_flags, task_config_changes
from workbench.presets import InvalidPreset, Preset, load_preset


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    training = subparsers.add_parser("train", help="sparse-reward TD3 with the SMPC dataset mixed in (resumable)")
    training.add_argument("--preset", type=Path, required=True)
    training.add_argument("--dataset", type=Path, help="expert dataset folder (omit or --no-expert: none)")
    training.add_argument(
        "--recovery-dataset",
        type=Path,
        metavar="DIR",
        help="also mix in this dataset of the same teacher planning from a policy's states (collect --from-policy); "
        "joined to the expert data, or with training.recovery_fraction > 0 a share of every batch all run",
    )
    add_field_flag(training, Options, "steps", required=True)
    training.add_argument("--out", type=Path, help="run folder (resumed if it has a checkpoint)")
    add_field_flag(training, Options, "backend")
    add_field_flag(training, Options, "seed")
    add_field_flag(
        training, TD3Config, "num_envs", default=None, help="environments per learner (default: the preset's)"
    )
    add_field_flag(training, TD3Config, "batch_size", default=None, help="N_b (default: the preset's)")
    add_field_flag(
        training,
        TD3Config,
        "cpu_update_threads",
        default=None,
        flag="--update-threads",
        dest="update_threads",
        help="torch threads for the updates on a CPU (default: the preset's, else 1); "
        "more only on cores nothing else uses",
    )
    training.add_argument("--no-expert", action="store_true", help="ablation: no expert mixing")
    add_field_flag(training, Options, "max_wall_s", help="stop (checkpointed) after this many seconds; rerun to resume")
    training.set_defaults(run=cmd_train)

    evaluation = subparsers.add_parser("eval", help="evaluate a checkpoint without exploration noise")
    evaluation.add_argument("--checkpoint", type=Path, required=True)
    add_field_flag(evaluation, Options, "episodes", default=100)
    add_field_flag(evaluation, Options, "backend")
    add_field_flag(evaluation, Options, "seed", default=100)
    evaluation.add_argument(
        "--episodes-out", type=Path, help="write one JSON line per episode here (closest approach, stalls, contacts)"
    )
    add_range_flags(evaluation)
    teacher = evaluation.add_mutually_exclusive_group()
    teacher.add_argument(
        "--teacher-preset",
        type=Path,
        metavar="PRESET",
        help="also run this preset's SMPC on the very same episodes and compare the two episode by episode",
    )
    add_field_flag(evaluation, Options, "tiles", default=8, flag="--teacher-tiles", dest="teacher_tiles")
    teacher.add_argument(
        "--teacher-result",
        type=Path,
        metavar="FILE",
        help="compare against the teacher of an earlier --teacher-preset result (same task config, seed, episodes)",
    )
    evaluation.set_defaults(run=cmd_eval)

    policy = subparsers.add_parser("export-policy", help="the trained actor as ONNX or TorchScript, with metadata")
    policy.add_argument("checkpoint", type=Path)
    policy.add_argument("--to", choices=("onnx", "torchscript"), required=True)
    policy.add_argument("--out", type=Path)
    policy.set_defaults(run=cmd_export_policy)


def cmd_train(args: argparse.Namespace) -> int:
    """Also the entry of every rank under torchrun (`torchrun --nproc-per-node N -m
    workbench.cli train ...`): each rank steps --num-envs environments of its own."""
    from rl.distributed import from_torchrun
    from rl.run import TrainingRun
    from workbench.pipeline.training import train_preset

    preset = load_preset(args.preset)
    out = args.out or Path("runs") / f"train-{preset.name}-{preset.content_hash}"
    overrides = {"num_envs": args.num_envs, "batch_size": args.batch_size, "cpu_update_threads": args.update_threads}
    if args.no_expert:
        overrides["expert_mixing"] = False
    group, device = from_torchrun()
    run = TrainingRun(
        out,
        args.steps,
        dataset=args.dataset,
        recovery=args.recovery_dataset,
        backend=args.backend,
        device=device,
        seed=args.seed,
        max_wall_s=args.max_wall_s,
        group=group,
    )
    metrics = train_preset(preset, run, **overrides)
    if group.leader:
        print(json.dumps({"run": str(out), "learners": group.world_size, **metrics}, indent=1))
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from rl.run import evaluate_checkpoint
    from workbench.planning.same_episodes import read_comparison

    teacher_preset = load_preset(args.teacher_preset) if args.teacher_preset else None  # refused before the run
    stored = read_comparison(args.teacher_result, args.seed, args.episodes) if args.teacher_result else None
    result = evaluate_checkpoint(
        args.checkpoint,
        args.episodes,
        args.backend,
        args.seed,
        args.episodes_out,
        task_config_changes(args),
        args.widen_ranges,
    )
    if teacher_preset is not None:
        result.update(_teacher_on_same_episodes(teacher_preset, result, args))
    elif stored is not None:
        result.update(_stored_teacher(stored, result, args))
    print(json.dumps(result, indent=1))
    return 0


def _teacher_on_same_episodes(preset: Preset, policy: dict, args: argparse.Namespace) -> dict:
    """The preset's SMPC on the policy's episodes (its task config as evaluated), and both
    compared episode by episode."""
    from costs.registry import cost_model
    from tasks.registry import make_task
    from workbench.planning.same_episodes import paired, teacher_on_episodes
    from workbench.planning.sim_spec import SimSpec

    if preset.task != policy["task"]:
        raise InvalidPreset(
            f"--teacher-preset {args.teacher_preset}: task {preset.task}, the policy's is {policy['task']}"
        )
    teacher = teacher_on_episodes(
        make_task(preset.task, policy["task_config"]),
        cost_model(preset.task, preset.weights),
        preset.planner,
        SimSpec(args.backend),
        args.episodes,
        args.seed,
        args.teacher_tiles,
    )
    return {
        "teacher_preset": preset.name,
        "teacher_on_same_episodes": teacher,
        "paired": paired(policy["policy_episode_times_s"], teacher["episode_times_s"]),
    }


def _stored_teacher(stored: dict, policy: dict, args: argparse.Namespace) -> dict:
    """The teacher's side from an earlier comparison's file, and both compared."""
    from workbench.planning.same_episodes import paired, stored_teacher

    teacher = stored_teacher(
        args.teacher_result, stored, policy["task"], policy["task_config"], args.seed, args.episodes
    )
    return {
        "teacher_preset": teacher["planner"],
        "teacher_on_same_episodes": teacher,
        "paired": paired(policy["policy_episode_times_s"], teacher["episode_times_s"]),
    }


def cmd_export_policy(args: argparse.Namespace) -> int:
    from deploy.export import export_policy

    print(f"wrote {export_policy(args.checkpoint, args.to, args.out)} (+ .json metadata)")
    return 0
