"""The `smpc2rl` command: one entry point, one subcommand per job.

Subcommands validate their flags at this boundary and pass plain values down. Jobs
the web UI will launch in the background are these same subcommands.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

import torch
from pydantic import ValidationError

from rl.dataset import DatasetError
from tasks.assets import AssetError
from tasks.logs import configure_logging
from workbench.cli import ablate, assets, bench, collect, deploy, docs, pipeline, plan, serve, train, tune
from workbench.presets import InvalidPreset, describe_errors

# In the order `smpc2rl --help` lists them.
GROUPS = (assets, serve, bench, plan, collect, train, pipeline, deploy, tune, ablate, docs)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="smpc2rl", description=__doc__)
    verbosity = parser.add_mutually_exclusive_group()
    verbosity.add_argument(
        "-v", "--verbose", action="store_const", dest="log_level", const=logging.DEBUG, default=logging.INFO,
        help="also debug lines (before the subcommand: smpc2rl -v train ...)",
    )  # fmt: skip
    verbosity.add_argument(
        "-q", "--quiet", action="store_const", dest="log_level", const=logging.WARNING,
        help="warnings and errors only: no per-evaluation or progress lines of the log (bars stay)",
    )  # fmt: skip
    subparsers = parser.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(args.log_level)
    # MuJoCo's thread pool steps the worlds on every core; torch's own pool would spin on
    # the same cores between its (small, batched) ops and halve physics throughput.
    torch.set_num_threads(1)
    # Lists of names (comma-separated flags, several positionals) are checked here, where
    # an empty list is allowed: argparse's `choices` refuses one.
    for field, allowed in getattr(args, "allowed", {}).items():
        bad = [value for value in getattr(args, field) if value not in allowed]
        if bad:
            parser.error(f"{field}: {bad} not in {', '.join(allowed)}")
    started = time.perf_counter()
    try:
        code = args.run(args)
    except ValidationError as error:
        print(f"error: {describe_errors(error)}", file=sys.stderr)
        return 2
    except (AssetError, InvalidPreset, ValueError, DatasetError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)  # an OSError names its file
        return 2
    if getattr(args, "timed", True):
        print(f"done in {time.perf_counter() - started:.1f} s", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
