"""`smpc2rl ablate FIGURE`: one of the paper's experiments as a resumable grid of runs."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from tasks.sim import BACKENDS
from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.experiments.ablation_budgets import ABLATION_BUDGETS
from workbench.experiments.ablations.figures import FIGURES


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    ablate = subparsers.add_parser("ablate", help="re-measure one of the paper's experiments on a preset")
    ablate.add_argument("figure", choices=FIGURES, help="which of the paper's figures to re-measure")
    ablate.add_argument("--preset", type=Path, required=True)
    add_field_flag(ablate, Options, "seeds", default=3)
    add_field_flag(
        ablate,
        Options,
        "workers",
        help="cells run side by side, a process each (each process's MuJoCo uses every core, so on a "
        "small CPU more than 2 gains little)",
    )
    ablate.add_argument("--budget", choices=tuple(ABLATION_BUDGETS), default="small")
    ablate.add_argument("--backend", choices=BACKENDS, default="mujoco")
    ablate.add_argument(
        "--out", type=Path, help="figure folder (default: runs/ablate-<figure>-<preset>-<budget>; reruns resume)"
    )
    ablate.add_argument(
        "--store", type=Path, help="where datasets and training runs live, keyed by settings (default: --out)"
    )
    ablate.set_defaults(run=cmd_ablate)


def cmd_ablate(args: argparse.Namespace) -> int:
    from workbench.experiments.ablations import run_figure
    from workbench.presets import load_preset

    preset = load_preset(args.preset)
    out = args.out or Path("runs") / f"ablate-{args.figure}-{preset.name}-{args.budget}"
    command = shlex.join(["smpc2rl", "ablate", *sys.argv[2:]]) if sys.argv[1:2] == ["ablate"] else "smpc2rl ablate"
    verdicts = run_figure(
        args.figure,
        preset,
        ABLATION_BUDGETS[args.budget],
        args.budget,
        args.seeds,
        args.backend,
        out,
        args.store,
        command,
        args.workers,
    )
    print(f"report: {out / 'report.md'}")
    for verdict in verdicts:
        print(f"  {verdict.state}: {verdict.claim} ({verdict.measured})")
    return 0
