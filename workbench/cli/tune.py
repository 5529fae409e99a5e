"""`smpc2rl tune`: its flags and handler (the search itself is `workbench.experiments.tune`).

Kept out of `workbench.cli` so that module only registers it; nothing heavy (optuna,
the planner) is imported until the command runs.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from dataclasses import dataclass
from pathlib import Path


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


def add_tune_parser(sub: argparse._SubParsersAction) -> None:
    from tasks.sim import BACKENDS
    from workbench.cli.main import _planner_flags, _positive_int, _rollout_substeps_flag, _wall_seconds
    from workbench.experiments.tune import METRICS

    tune = sub.add_parser("tune", help="search the preset's cost weights (Optuna TPE) for success in one contact mode")
    tune.add_argument("--preset", type=Path, required=True, help="the start: its task, weights and planner")
    tune.add_argument(
        "--budget",
        choices=tuple(TUNE_BUDGETS),
        default="small",
        help=", ".join(f"{k}: {v.trials} trials x {v.episodes} episodes" for k, v in TUNE_BUDGETS.items()),
    )
    tune.add_argument("--trials", type=_positive_int, help="search up to this many trials in all (default: budget's)")
    tune.add_argument("--episodes", type=_positive_int, help="episodes per trial, side by side (default: budget's)")
    tune.add_argument(
        "--objective",
        default="success,intended,time",
        help=f"ordered metrics (lexicographic) or metric=weight pairs (weighted sum); metrics: {', '.join(METRICS)}",
    )
    tune.add_argument("--seed", type=int, default=0, help="the episodes' and the sampler's seed")
    tune.add_argument("--out", type=Path, help="search folder (default runs/tune-<preset>-<hash>; reruns resume)")
    tune.add_argument("--backend", choices=BACKENDS, default="mujoco")
    tune.add_argument(
        "--search-planner", action="store_true", help="also search sigma_min, sigma_max and the horizon T"
    )
    tune.add_argument(
        "--no-start", action="store_true", help="do not spend the first trial on the preset's own weights"
    )
    tune.add_argument("--startup-trials", type=int, default=10, help="random trials before TPE models the results")
    tune.add_argument(
        "--max-wall-s", type=_wall_seconds, help="start no trial after this many seconds; rerun to continue"
    )
    tune.add_argument("--freeze-into", type=Path, help="also save the best trial's preset in this folder")
    _planner_flags(tune)
    _rollout_substeps_flag(tune)
    tune.set_defaults(run=cmd_tune)


def cmd_tune(args: argparse.Namespace) -> int:
    from workbench.cli.main import _planner_config
    from workbench.experiments.tune import SearchRequest, TuneError, run_search
    from workbench.presets import load_preset, save_preset

    if importlib.util.find_spec("optuna") is None:
        raise TuneError("tune needs optuna: pip install 'smpc2rl[tune]'")
    preset = load_preset(args.preset)
    budget = TUNE_BUDGETS[args.budget]
    if args.startup_trials < 0:
        raise TuneError(f"--startup-trials {args.startup_trials} must be >= 0")
    request = SearchRequest(
        preset=preset,
        out=args.out or Path("runs") / f"tune-{preset.name}-{preset.content_hash}",
        trials=args.trials or budget.trials,
        episodes=args.episodes or budget.episodes,
        seed=args.seed,
        objective=args.objective,
        backend=args.backend,
        planner=_planner_config(args, preset.planner),
        search_planner=args.search_planner,
        start_from_preset=not args.no_start,
        startup_trials=args.startup_trials,
        max_wall_s=args.max_wall_s,
        rollout_substeps=args.rollout_substeps,
    )
    result = run_search(request, log=lambda line: print(line, flush=True))
    if args.freeze_into and "preset" in result:
        result["preset_copy"] = str(save_preset(load_preset(result["preset"]), args.freeze_into))
    print(json.dumps(result, indent=1))
    return 0
