"""Waiting on a condition with a deadline: tests poll, they never sleep for a fixed time."""

from __future__ import annotations

import time
from collections.abc import Callable

# Deadlines sized for a loaded two-core machine drawing the page in software.
PAGE_TIMEOUT_S = 120.0


def until(condition: Callable[[], object], timeout: float, what: str, interval: float = 0.05) -> object:
    """The condition's first truthy value, or an AssertionError naming `what`."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(interval)
