"""`smpc2rl collect` (tiled expert collection), `dataset-info` and `export` (of a dataset)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from rl.dataset import ContactFilter
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.cli.planner_flags import add_rollout_flags, sim_spec
from workbench.collection.collect import CollectSettings
from workbench.collection.handover import PolicyStarts
from workbench.presets import Preset, load_preset


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    collect = subparsers.add_parser("collect", help="tiled SMPC expert collection into a dataset folder")
    collect.add_argument("--preset", type=Path, required=True)
    add_field_flag(collect, Options, "dataset_samples", metavar="N", required=True, deprecated=("--samples",))
    add_field_flag(collect, Options, "tiles", default=8, metavar="M")
    add_field_flag(collect, Options, "backend")
    add_field_flag(collect, Options, "seed")
    add_field_flag(collect, Options, "shard_samples", default=CollectSettings.shard_samples)
    add_field_flag(collect, Options, "workers")
    collect.add_argument("--devices", help="with --workers: one CUDA device per worker, e.g. cuda:0,cuda:1")
    collect.add_argument("--gpus", help="'all' or N: one worker per GPU (sets --workers and --devices)")
    add_field_flag(
        collect, Options, "max_episodes_without_success", default=CollectSettings.max_episodes_without_success
    )
    add_rollout_flags(collect)
    add_field_flag(
        collect, ContactFilter, "modes", flag="--contact-mode", dest="contact_modes", many=True, default=None,
        help="keep only episodes mostly in these contact modes, comma-separated (default: the preset's filter)",
    )  # fmt: skip
    add_field_flag(
        collect,
        ContactFilter,
        "min_share",
        flag="--min-mode-share",
        dest="min_mode_share",
        default=None,
        shown_default="0.8",
    )
    collect.add_argument(
        "--from-policy",
        type=Path,
        metavar="CHECKPOINT",
        help="recovery data: each episode begins where this trained policy hands over to the teacher, at a step "
        "drawn over the steps it ran (workbench.collection.handover)",
    )
    add_field_flag(collect, Options, "handover_max_s", default=None, metavar="SECONDS")
    collect.add_argument("--out", type=Path, help="dataset folder (resumed if it exists)")
    collect.set_defaults(run=cmd_collect)

    info = subparsers.add_parser(
        "dataset-info", help="teacher success, completion times and contact modes of a dataset"
    )
    info.add_argument("dataset", type=Path)
    info.set_defaults(run=cmd_dataset_info)

    export = subparsers.add_parser("export", help="export a dataset to npz, hdf5, minari or a Rerun recording")
    export.add_argument("dataset", type=Path)
    export.add_argument("--to", choices=("npz", "hdf5", "minari", "rerun"), required=True)
    export.add_argument("--out", type=Path, help="output path (default: next to the dataset)")
    export.add_argument("--force", action="store_true", help="replace an existing export at that path")
    export.set_defaults(run=cmd_export)


def cmd_collect(args: argparse.Namespace) -> int:
    import torch

    from workbench.collection.collect import collect

    preset = load_preset(args.preset)
    out = args.out or Path("runs") / f"dataset-{preset.name}-{preset.content_hash}"
    settings = CollectSettings(
        samples=args.dataset_samples,
        tiles=args.tiles,
        sim=sim_spec(args),
        seed=args.seed,
        shard_samples=args.shard_samples,
        max_episodes_without_success=args.max_episodes_without_success,
        contact_filter=_contact_filter(args),
        policy_starts=_policy_starts(args, preset),
    )
    if int(os.environ.get("WORLD_SIZE", "1")) > 1:
        return _collect_as_torchrun_rank(preset, settings, out, args)
    workers, devices = args.workers, args.devices.split(",") if args.devices else None
    if args.gpus is not None:
        from workbench.collection.parallel import gpu_devices

        if args.backend != "warp":
            raise ValueError(f"--gpus {args.gpus} collects on CUDA: it needs --backend warp, not {args.backend}")
        devices = gpu_devices(args.gpus, torch.cuda.device_count())
        workers = len(devices)
    if workers > 1:
        from workbench.collection.parallel import collect_parallel

        manifest = collect_parallel(preset, settings, out, workers, devices)
    else:
        manifest = collect(preset, settings, out)
    print(json.dumps({"dataset": str(out), "samples": manifest.samples, **manifest.statistics.summary()}, indent=1))
    return 0


def _collect_as_torchrun_rank(preset: Preset, settings: CollectSettings, out: Path, args: argparse.Namespace) -> int:
    """Under torchrun every rank is one worker (`workbench.collection.parallel`); rank 0 prints."""
    from workbench.collection.parallel import collect_as_torchrun_rank

    if args.workers > 1 or args.gpus is not None or args.devices:
        raise ValueError("under torchrun each rank is one worker: leave out --workers, --gpus and --devices")
    manifest = collect_as_torchrun_rank(preset, settings, out)
    if manifest is not None:
        summary = {"dataset": str(out), "workers": int(os.environ["WORLD_SIZE"]), "samples": manifest.samples}
        print(json.dumps({**summary, **manifest.statistics.summary()}, indent=1))
    return 0


def _policy_starts(args: argparse.Namespace, preset: Preset) -> PolicyStarts | None:
    if args.from_policy is None:
        if args.handover_max_s is not None:
            raise ValueError("--handover-max-s needs --from-policy")
        return None
    if not args.from_policy.is_file():
        raise ValueError(f"--from-policy {args.from_policy}: no such checkpoint")
    if args.handover_max_s is None:
        return PolicyStarts(args.from_policy, make_task(preset.task, preset.task_config).config.max_steps)
    return PolicyStarts(args.from_policy, max(1, round(args.handover_max_s / CONTROL_DT)))


def _contact_filter(args: argparse.Namespace) -> ContactFilter | None:
    if args.contact_modes is None:
        if args.min_mode_share is not None:
            raise ValueError("--min-mode-share needs --contact-mode")
        return None
    share = {} if args.min_mode_share is None else {"min_share": args.min_mode_share}
    return ContactFilter(modes=tuple(args.contact_modes), **share)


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
        "seed": manifest.seed,
        "code_version": manifest.code_version,
        "libraries": manifest.libraries,
        "contact_filter": manifest.contact_filter.model_dump(mode="json") if manifest.contact_filter else None,
        "policy_starts": manifest.policy_starts.model_dump() if manifest.policy_starts else None,
        **manifest.statistics.summary(),
    }
    print(json.dumps(info, indent=1))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from workbench.collection.export import export_dataset

    path = export_dataset(args.dataset, args.to, args.out, force=args.force)
    print(f"wrote {path}")
    return 0
