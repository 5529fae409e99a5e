"""How much of the machine the page's connections may take from the live planner.

viser serves every websocket on one event-loop thread, and the planner shares the
interpreter with it. A handshake is not free: viser builds a client handle and replays
the whole scene (meshes, GUI) to the new tab, and each message a tab sends runs its
handlers there and, for a widget, a callback on viser's thread pool. On a small
CPU, bursts of reconnecting tabs and a tab flooding a slider each take most of the
planner's replans (docs/BENCHMARKS.md, `bench serve-load`). So
the access guard (`workbench.ui.access`) holds connections to a budget:

- at most `MAX_CLIENTS` page websockets open at once; one more is refused (HTTP 503);
- handshakes drawn from a token bucket (`HANDSHAKE_BURST` back to back, then
  `HANDSHAKES_PER_S`); one beyond is refused (HTTP 503, `Retry-After`), answered after
  `REFUSAL_DELAY_S`; viser's page reconnects by itself, so a refused tab comes back a
  moment later;
- each connection's incoming messages drawn from a bucket of its own
  (`MESSAGE_BURST`, then `MESSAGES_PER_S`); a faster sender is not cut but read more
  slowly, so its socket fills and TCP slows it down, and the last value it sent still
  arrives.

Refusals are logged (at most one line per `LOG_EVERY_S`, with a count of the others).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

# Open page websockets at once. 20 tabs hold with the planner at full rate (measured);
# past a few dozen, every scene update is sent that many times from one thread.
MAX_CLIENTS = 32
# Handshakes accepted back to back: every tab of a 20-tab session reloading at once.
HANDSHAKE_BURST = 24
# Handshakes per second beyond the burst. One costs the server some milliseconds of
# one thread (its scene replayed); at this rate connection churn takes a few percent of
# a core, and a burst of reconnecting tabs cannot hold the planner for long.
HANDSHAKES_PER_S = 4.0
# Messages per second one connection may deliver to viser. A page sends its camera and
# the widget being dragged at most at its frame rate (60/s); twice that leaves margin.
MESSAGES_PER_S = 120.0
MESSAGE_BURST = 240
# At most one refusal line per this many seconds (a flood of refusals is one line).
LOG_EVERY_S = 5.0
# A refusal for the budget is answered this late. Refusing is cheap but not free (a TCP
# accept, an HTTP parse, a response): a script reconnecting as fast as it is refused had
# the event loop refusing ~600 handshakes/s and the planner starved for as long (measured);
# answered late, a client gets at most one refusal per connection it holds open per this.
REFUSAL_DELAY_S = 0.5

log = logging.getLogger("smpc2rl.workbench")


@dataclass
class TokenBucket:
    """`burst` tokens at first, refilled at `rate_per_s`, never above `burst`."""

    rate_per_s: float
    burst: float
    clock: Callable[[], float] = time.monotonic
    tokens: float = field(init=False)
    stamp: float = field(init=False)

    def __post_init__(self) -> None:
        self.tokens, self.stamp = self.burst, self.clock()

    def _refill(self) -> None:
        now = self.clock()
        self.tokens = min(self.burst, self.tokens + (now - self.stamp) * self.rate_per_s)
        self.stamp = now

    def take(self) -> bool:
        """One token if there is one (True), else nothing is taken (False)."""
        self._refill()
        if self.tokens < 1:
            return False
        self.tokens -= 1
        return True

    def wait_s(self) -> float:
        """Take one token, owing it if there is none: how long to wait until it is paid."""
        self._refill()
        self.tokens -= 1
        return max(0.0, -self.tokens / self.rate_per_s)


@dataclass
class ConnectionBudget:
    """Admits or refuses each page websocket; the counts say what it did."""

    max_clients: int = MAX_CLIENTS
    handshakes_per_s: float = HANDSHAKES_PER_S
    handshake_burst: int = HANDSHAKE_BURST
    messages_per_s: float = MESSAGES_PER_S
    message_burst: int = MESSAGE_BURST
    clock: Callable[[], float] = time.monotonic
    admitted: int = 0
    refused: int = 0
    last_handshake: float = float("-inf")  # when the last websocket was admitted (clock time)
    _handshakes: TokenBucket = field(init=False)
    _logged_at: float = field(init=False, default=float("-inf"))
    _unlogged: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        self._handshakes = TokenBucket(self.handshakes_per_s, self.handshake_burst, self.clock)

    def admit(self, open_clients: int) -> str | None:
        """None to accept one more websocket while `open_clients` are open, else why not."""
        if open_clients >= self.max_clients:
            reason = f"{open_clients} tabs are open, at most {self.max_clients}"
        elif not self._handshakes.take():
            reason = (
                f"more than {self.handshake_burst} tabs connected at once "
                f"(then at most {self.handshakes_per_s:g} per second)"
            )
        else:
            self.admitted += 1
            self.last_handshake = self.clock()
            return None
        self.refused += 1
        self._log(reason)
        return reason

    def messages(self) -> TokenBucket:
        """A new connection's bucket for the messages it sends."""
        return TokenBucket(self.messages_per_s, self.message_burst, self.clock)

    def _log(self, reason: str) -> None:
        now = self.clock()
        if now - self._logged_at < LOG_EVERY_S:
            self._unlogged += 1
            return
        others = f" ({self._unlogged} more refused since the last line)" if self._unlogged else ""
        log.warning("smpc2rl workbench: refused a connection: %s%s", reason, others)
        self._logged_at, self._unlogged = now, 0
