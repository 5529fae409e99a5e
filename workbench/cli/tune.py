"""`smpc2rl tune`: its flags and handler (the search itself is `workbench.experiments.tune`).

Nothing heavy (optuna, the search) is imported until the command runs.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from dataclasses import dataclass
from pathlib import Path

from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.cli.planner_flags import add_planner_flags, add_rollout_flags, planner_config


@dataclass(frozen=True)
class TuneBudget:
    trials: int
    episodes: int  # per trial, side by side


TUNE_BUDGETS = {
    # toy_push on two CPU cores in a few minutes
    "small": TuneBudget(trials=30, episodes=16),
    # a Spot task at K=32 on two CPU cores: hours
    "cpu": TuneBudget(trials=60, episodes=16),
    # a Spot task on one GPU
    "gpu": TuneBudget(trials=100, episodes=32),
}


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    from workbench.experiments.tune import METRICS, SearchRequest, SearchSettings

    tune = subparsers.add_parser(
        "tune", help="search the preset's cost weights (Optuna TPE) for success in one contact mode"
    )
    tune.add_argument("--preset", type=Path, required=True, help="the start: its task, weights and planner")
    tune.add_argument(
        "--budget",
        choices=tuple(TUNE_BUDGETS),
        default="small",
        help=", ".join(f"{k}: {v.trials} trials x {v.episodes} episodes" for k, v in TUNE_BUDGETS.items()),
    )
    add_field_flag(
        tune, Options, "trials", default=None, help="search up to this many trials in all (default: budget's)"
    )
    add_field_flag(tune, Options, "episodes", default=None, help="episodes per trial, side by side (default: budget's)")
    tune.add_argument(
        "--objective",
        default="success,intended,time",
        help=f"ordered metrics (lexicographic) or metric=weight pairs (weighted sum); metrics: {', '.join(METRICS)}",
    )
    add_field_flag(tune, Options, "seed", help="the episodes' and the sampler's seed")
    tune.add_argument("--out", type=Path, help="search folder (default runs/tune-<preset>-<hash>; reruns resume)")
    add_field_flag(tune, Options, "backend")
    tune.add_argument(
        "--search-planner", action="store_true", help="also search sigma_min, sigma_max and the horizon T"
    )
    tune.add_argument(
        "--no-start", action="store_true", help="do not spend the first trial on the preset's own weights"
    )
    add_field_flag(
        tune,
        SearchSettings,
        "startup_trials",
        default=SearchRequest.startup_trials,
        help="random trials before TPE models the results",
    )
    add_field_flag(tune, Options, "max_wall_s", help="start no trial after this many seconds; rerun to continue")
    tune.add_argument("--freeze-into", type=Path, help="also save the best trial's preset in this folder")
    add_planner_flags(tune, from_preset=True)
    add_rollout_flags(tune, iterations=False)
    tune.set_defaults(run=cmd_tune)


def cmd_tune(args: argparse.Namespace) -> int:
    from workbench.experiments.tune import SearchRequest, TuneError, run_search
    from workbench.presets import load_preset, save_preset

    if importlib.util.find_spec("optuna") is None:
        raise TuneError("tune needs optuna: pip install 'smpc2rl[tune]'")
    preset = load_preset(args.preset)
    budget = TUNE_BUDGETS[args.budget]
    request = SearchRequest(
        preset=preset,
        out=args.out or Path("runs") / f"tune-{preset.name}-{preset.content_hash}",
        trials=args.trials or budget.trials,
        episodes=args.episodes or budget.episodes,
        seed=args.seed,
        objective=args.objective,
        backend=args.backend,
        planner=planner_config(args, preset.planner),
        search_planner=args.search_planner,
        start_from_preset=not args.no_start,
        startup_trials=args.startup_trials,
        max_wall_s=args.max_wall_s,
        rollout_substeps=args.rollout_substeps,
        rollout_integrator=args.rollout_integrator,
        compile_step=args.compile_step,
    )
    result = run_search(request, log=lambda line: print(line, flush=True))
    if args.freeze_into and "preset" in result:
        result["preset_copy"] = str(save_preset(load_preset(result["preset"]), args.freeze_into))
    print(json.dumps(result, indent=1))
    return 0
