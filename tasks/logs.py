"""Where the project's log lines go when a command (or a worker process it spawns) runs.

Library code logs through `logging`; the entry point decides where that goes: stderr,
one line a message, so stdout keeps only a command's results (JSON, tables, the page's
address). Kept at the bottom of the layers so a worker process of any layer can set up
the same logging as the command that spawned it.
"""

from __future__ import annotations

import logging
import sys

# The project's packages log what a user of the command should see (INFO); other
# libraries only their warnings.
PACKAGES = ("tasks", "costs", "rl", "deploy", "workbench")


def configure_logging() -> None:
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")
    handler = _CurrentStderr()
    handler.setFormatter(logging.Formatter("smpc2rl: %(message)s"))
    for name in PACKAGES:
        package = logging.getLogger(name)
        if not package.handlers:
            package.addHandler(handler)
        package.setLevel(logging.INFO)
        package.propagate = False


class _CurrentStderr(logging.Handler):
    """Writes to whatever `sys.stderr` is at the time (a caller or test may swap it), not the
    stream of the first call."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(self.format(record) + "\n")
        except Exception:  # logging must not raise into the caller
            self.handleError(record)
