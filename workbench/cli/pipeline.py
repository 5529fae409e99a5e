"""`smpc2rl run-preset`: one preset from teacher to report, headless and resumable."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.pipeline.budgets import BUDGETS
from workbench.presets import load_preset


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    preset_run = subparsers.add_parser(
        "run-preset", help="preset -> teacher, dataset, TD3, eval, export, sim2sim, report"
    )
    preset_run.add_argument("preset", type=Path)
    preset_run.add_argument("--budget", choices=tuple(BUDGETS), default="small")
    add_field_flag(
        preset_run,
        Options,
        "max_wall_s",
        flag="--train-wall-s",
        dest="train_wall_s",
        help="end this call's training after so many seconds and report on the checkpoint; rerun to resume",
    )
    add_field_flag(
        preset_run,
        Options,
        "dataset_samples",
        metavar="N",
        default=None,
        deprecated=("--samples",),
        help="expert samples to collect instead of the budget's (size ablations)",
    )
    add_field_flag(preset_run, Options, "train_steps", default=None)
    add_field_flag(preset_run, Options, "backend")
    preset_run.add_argument("--out", type=Path, help="run folder (default: runs/preset-<name>-<hash>; reruns resume)")
    preset_run.set_defaults(run=cmd_run_preset)


def cmd_run_preset(args: argparse.Namespace) -> int:
    from workbench.pipeline.run_preset import run_preset
    from workbench.planning.sim_spec import SimSpec

    preset = load_preset(args.preset)
    out = args.out or Path("runs") / f"preset-{preset.name}-{preset.content_hash}"
    _, verdicts = run_preset(
        preset, args.budget, out, SimSpec(args.backend), args.train_wall_s, args.dataset_samples, args.train_steps
    )
    print(f"report: {out / 'report.md'}")
    for verdict in verdicts:
        state = "pass" if verdict.passed else "MISSED"
        print(f"  {verdict.name}: required {verdict.required}, measured {verdict.measured}: {state}")
    missed = [v.name for v in verdicts if not v.passed]
    if missed:
        print(f"run-preset: thresholds missed: {', '.join(missed)}", file=sys.stderr)
        return 1
    return 0
