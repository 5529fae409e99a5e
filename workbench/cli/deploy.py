"""`smpc2rl deploy sim2sim`: an exported policy through the runtime on classic MuJoCo."""

from __future__ import annotations

import argparse
from pathlib import Path

from deploy.sim2sim import Disturbances, sim2sim
from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.cli.output import emit


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    deploy = subparsers.add_parser("deploy", help="deployment checks of an exported policy")
    deploy_sub = deploy.add_subparsers(dest="deploy_command", required=True)
    check = deploy_sub.add_parser("sim2sim", help="the exported policy through the runtime on classic MuJoCo")
    check.add_argument("--policy", type=Path, required=True, help="an exported .onnx or .ts.pt (with its .json)")
    add_field_flag(check, Options, "episodes", default=50)
    add_field_flag(check, Disturbances, "position_noise_m", flag="--position-noise", dest="position_noise", metavar="S")
    add_field_flag(check, Disturbances, "velocity_noise", metavar="S")
    add_field_flag(check, Disturbances, "latency_cycles", flag="--latency", dest="latency", metavar="C")
    check.add_argument(
        "--low-level-on-board",
        action="store_true",
        help=Disturbances.model_fields["low_level_on_board"].description,
    )
    add_field_flag(check, Options, "seed", default=1000)
    check.add_argument("--min-success", type=float, help="exit 1 below this success rate")
    check.add_argument("--out", help="write the summary JSON here")
    check.set_defaults(run=cmd_sim2sim)


def cmd_sim2sim(args: argparse.Namespace) -> int:
    disturbances = Disturbances(
        position_noise_m=args.position_noise,
        velocity_noise=args.velocity_noise,
        latency_cycles=args.latency,
        low_level_on_board=args.low_level_on_board,
    )
    summary = sim2sim(args.policy, args.episodes, disturbances, args.seed)
    emit(summary, args.out)
    if args.min_success is not None and summary["success_rate"] < args.min_success:
        print(f"sim2sim: success {summary['success_rate']:.0%} is below --min-success {args.min_success:.0%}")
        return 1
    return 0
