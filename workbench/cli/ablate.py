"""`smpc2rl ablate FIGURE`: one of the paper's experiments as a resumable grid of runs."""

from __future__ import annotations

import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    ablate = subparsers.add_parser("ablate", help="re-measure one of the paper's experiments on a preset")
    ablate.set_defaults(run=lambda args: 2)
