"""Where the project's log lines go when a command (or a worker process it spawns) runs.

Library code logs through `logging`; the entry point decides where that goes: stderr,
one line a message, so stdout keeps only a command's results (JSON, tables, the page's
address). Kept at the bottom of the layers so a worker process of any layer can set up
the same logging as the command that spawned it.
"""

from __future__ import annotations

import logging
import sys

from tqdm import tqdm

# The project's packages log what a user of the command should see (INFO); other
# libraries only their warnings.
PACKAGES = ("tasks", "costs", "rl", "deploy", "workbench")


def configure_logging(level: int = logging.INFO) -> None:
    """One handler for the project's packages at `level` (the CLI's `--verbose` / `--quiet`
    pick DEBUG / WARNING); a second call only sets the level."""
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")
    handler = _CurrentStderr()
    handler.setFormatter(logging.Formatter("smpc2rl: %(message)s"))
    for name in PACKAGES:
        package = logging.getLogger(name)
        if not package.handlers:
            package.addHandler(handler)
        package.setLevel(level)
        package.propagate = False


class _CurrentStderr(logging.Handler):
    """Writes to whatever `sys.stderr` is at the time (a caller or test may swap it), not the
    stream of the first call, through tqdm, so a line logged while a progress bar is drawn
    goes above the bar instead of tearing it."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:  # logging must not raise into the caller
            self.handleError(record)


def project_level() -> int:
    """The level `configure_logging` last set, for worker processes to set up alike."""
    return logging.getLogger(PACKAGES[0]).getEffectiveLevel()
