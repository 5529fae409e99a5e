"""Giving the memory of closed connections back, without the planner paying for it.

Every page websocket leaves reference cycles behind when it closes: viser cancels the
connection's producer tasks, and each cancellation's exception holds its traceback,
whose frames hold the task, the connection and memoryviews of the frames it was sending
(found only by a full collection). Python's full collection runs rarely (once the old
generation has grown by a quarter) and walks the whole heap: the models, meshes and
libraries of the page, hundreds of thousands of objects, with the GIL held for long
enough on a loaded small machine to stall the planner (docs/BENCHMARKS.md); and what it
frees stays scattered in glibc's arenas instead of going back to the system. So the
page:

- freezes the start-up heap (`gc.freeze`) once the page is built: collections walk only
  what came since, in milliseconds. A start-up object that later becomes cyclic garbage
  is kept until the page stops: at most the start-up heap itself, already resident;
- after connections have come and gone (`QUIET_S` without a new handshake, or every
  `TRIM_EVERY_S` while they keep coming), collects and returns the freed memory to the
  system with glibc's `malloc_trim` (off glibc, the collection alone).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import time
from collections.abc import Callable

# A clean-up waits for the handshakes to stop this long (their connections closing with them).
QUIET_S = 1.0
# ...but not longer than this while connections keep coming.
TRIM_EVERY_S = 10.0


def _malloc_trim() -> Callable[[int], int] | None:
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name).malloc_trim if name else None
    except (OSError, AttributeError):  # not glibc
        return None


def freeze_startup() -> None:
    """Collect, then leave everything alive now out of later collections."""
    gc.collect()
    gc.freeze()


def unfreeze() -> None:
    """The page stopped: its start-up objects are collectable again."""
    gc.unfreeze()


class HeapTrim:
    """Call `after_handshakes` often (the page's render loop does); it cleans up when due."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._trim = _malloc_trim()
        self._clock = clock
        self._cleaned_after = 0  # handshakes seen at the last clean-up
        self._last = clock()
        self.trims = 0

    def after_handshakes(self, handshakes: int, last_handshake: float) -> bool:
        """Clean up if handshakes happened since the last clean-up and they have paused
        (or it is long since the last one); whether it did."""
        now = self._clock()
        if handshakes == self._cleaned_after:
            return False
        if now - last_handshake < QUIET_S and now - self._last < TRIM_EVERY_S:
            return False
        gc.collect()
        if self._trim is not None:
            self._trim(0)  # ctypes lets go of the GIL meanwhile
        self._cleaned_after, self._last = handshakes, now
        self.trims += 1
        return True
