"""`smpc2rl ablate`: the paper's experiments (its training figure, Q1-Q4 and the appendix
ablations) re-measured on this code, one resumable grid of ordinary runs per figure.

`figures` says what each figure's cells change, `grid` runs them (collect, train, eval,
and the teacher for Q1), `verdicts` turns the numbers into the paper's claims, `report`
writes results.jsonl, the PNG and report.md. `run_figure` does all of it for one figure,
`run_figures` for several on one store with their cells scheduled together.
"""

from __future__ import annotations

import time
from pathlib import Path

from workbench.experiments.ablation_budgets import AblationBudget
from workbench.experiments.ablations.grid import run_grids
from workbench.experiments.ablations.report import write_report
from workbench.experiments.ablations.verdicts import Verdict
from workbench.planning.sim_spec import SimSpec
from workbench.presets import Preset


def run_figure(
    figure_name: str,
    preset: Preset,
    budget: AblationBudget,
    budget_name: str,
    seeds: int,
    sim: SimSpec,
    out: Path,
    store: Path | None = None,
    command: str = "",
    workers: int = 1,
) -> list[Verdict]:
    """Run or resume the figure's grid into `out`, `workers` cells at a time, then write its
    results and report."""
    started = time.perf_counter()
    grids = run_grids([figure_name], preset, budget, budget_name, seeds, sim, [out], store or out, workers)
    ((figure, results),) = grids
    return write_report(out, figure, preset, results, command, time.perf_counter() - started)


def run_figures(
    figure_names: list[str],
    preset: Preset,
    budget: AblationBudget,
    budget_name: str,
    seeds: int,
    sim: SimSpec,
    out: Path,
    store: Path | None = None,
    command: str = "",
    workers: int = 1,
) -> dict[str, list[Verdict]]:
    """Run or resume the figures into `out/<figure>/` on one store (default `out/store`),
    their cells in one pool of `workers`, with `out/progress.json` counting every cell;
    then write each figure's results and report."""
    started = time.perf_counter()
    outs = [out / name for name in figure_names]
    store = store or out / "store"
    grids = run_grids(
        figure_names, preset, budget, budget_name, seeds, sim, outs, store, workers, overall=out / "progress.json"
    )
    wall_s = time.perf_counter() - started
    return {
        figure.name: write_report(folder, figure, preset, results, command, wall_s)
        for (figure, results), folder in zip(grids, outs, strict=True)
    }
