"""`smpc2rl ablate FIGURE [FIGURE ...]`: the paper's experiments as resumable grids of runs.

One figure writes its folder `--out`; several (or `all`) write `--out/<figure>/` each, on
one store (`--out/store` unless `--store`), with their cells scheduled in one pool.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from tasks.sim import BACKENDS
from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.cli.planner_flags import sim_spec
from workbench.experiments.ablation_budgets import ABLATION_BUDGETS, AblationBudget
from workbench.experiments.ablations.figures import ALL_FIGURES, FIGURES, build_figure

if TYPE_CHECKING:
    from workbench.presets import Preset


def figure_names(chosen: list[str]) -> list[str]:
    """The figures named on the command line, `all` spelled out, in the paper's order."""
    if ALL_FIGURES in chosen:
        if len(chosen) > 1:
            raise ValueError(f"figure: '{ALL_FIGURES}' already names every figure; give it alone")
        return list(FIGURES)
    repeated = sorted({name for name in chosen if chosen.count(name) > 1})
    if repeated:
        raise ValueError(f"figure: {', '.join(repeated)} named twice; name each figure once")
    return [name for name in FIGURES if name in chosen]


def figures_shown_by(preset: Preset, budget: AblationBudget, names: list[str]) -> list[str]:
    """`all` on a preset whose task cannot show a figure (q4 without contact-mode terms)
    runs the others and says which it left out; a figure named alone still fails."""
    shown = []
    for name in names:
        try:
            build_figure(name, preset, budget)
        except ValueError as error:
            print(f"smpc2rl: ablate all: not running {name}: {error}", file=sys.stderr)
            continue
        shown.append(name)
    return shown


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    ablate = subparsers.add_parser("ablate", help="re-measure one of the paper's experiments on a preset")
    ablate.add_argument(
        "figure",
        nargs="+",
        choices=(*FIGURES, ALL_FIGURES),
        help="which of the paper's figures to re-measure; several (or 'all') run their cells in one pool",
    )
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
        "--out",
        type=Path,
        help="one figure: its folder (default: runs/ablate-<figure>-<preset>-<budget>); several: the folder of "
        "their folders (default: runs/ablate-<preset>-<budget>); reruns resume",
    )
    ablate.add_argument(
        "--store",
        type=Path,
        help="where datasets and training runs live, keyed by settings (default: --out, or --out/store for "
        "several figures)",
    )
    ablate.set_defaults(run=cmd_ablate)


def cmd_ablate(args: argparse.Namespace) -> int:
    from workbench.experiments.ablations import run_figure, run_figures
    from workbench.presets import load_preset

    names = figure_names(args.figure)
    preset = load_preset(args.preset)
    command = shlex.join(["smpc2rl", "ablate", *sys.argv[2:]]) if sys.argv[1:2] == ["ablate"] else "smpc2rl ablate"
    budget = ABLATION_BUDGETS[args.budget]
    sim = sim_spec(args)
    if args.figure == [ALL_FIGURES]:
        names = figures_shown_by(preset, budget, names)
    if len(names) == 1:
        out = args.out or Path("runs") / f"ablate-{names[0]}-{preset.name}-{args.budget}"
        run = run_figure(names[0], preset, budget, args.budget, args.seeds, sim, out, args.store, command, args.workers)
        found = {names[0]: run}
        reports = {names[0]: out / "report.md"}
    else:
        out = args.out or Path("runs") / f"ablate-{preset.name}-{args.budget}"
        found = run_figures(names, preset, budget, args.budget, args.seeds, sim, out, args.store, command, args.workers)
        reports = {name: out / name / "report.md" for name in names}
    for name in names:
        print(f"report: {reports[name]}")
        for verdict in found[name]:
            print(f"  {verdict.state}: {verdict.claim} ({verdict.measured})")
    return 0
