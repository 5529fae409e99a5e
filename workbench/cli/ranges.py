"""`--task-config FILE` (repeatable) and `--widen-ranges F`: the episode ranges `eval` and `plan` run on.

Both commands run on their preset's (or checkpoint's) ranges by default; these flags
change them the same way in both (`tasks.ranges`), so a policy and its teacher can be
measured beyond what the policy trained on, on the same episodes (same `--seed`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tasks.files import read_document
from tasks.ranges import merged
from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.presets import InvalidPreset


def add_range_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--task-config",
        type=Path,
        metavar="FILE",
        action="append",
        help="a JSON object of task-config fields (ranges, randomisation) laid over the preset's; "
        "repeat to lay several, each over the ones before; presets/ranges/ has examples",
    )
    add_field_flag(parser, Options, "widen_ranges")


def task_config_changes(args: argparse.Namespace) -> dict:
    """The override files' fields ({} without one), each laid over the ones before it (key
    by key, as over the preset's), refused with the file's name when it is not a JSON
    object."""
    changes: dict = {}
    for path in args.task_config or ():
        changes = merged(changes, _read_changes(path))
    return changes


def _read_changes(path: Path) -> dict:
    try:
        changes = json.loads(read_document(path))
    except (OSError, ValueError) as error:  # a refused file, bad UTF-8 or bad JSON
        raise InvalidPreset(f"--task-config {path}: {error}") from None
    if not isinstance(changes, dict):
        raise InvalidPreset(f"--task-config {path}: must hold a JSON object of task-config fields")
    return changes
