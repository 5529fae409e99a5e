"""Who may use the workbench page: whoever holds this launch's URL, from the page's own address.

The page's websocket can do whatever the page can (load presets, freeze them, start
collection jobs), and a browser lets any web page the user visits open a websocket to
127.0.0.1. So every request to the server is screened before viser sees it:

- **A per-launch secret token**, as Jupyter has, is the first path segment of the URL
  `smpc2rl serve` prints (`http://127.0.0.1:8080/<token>/`). viser's client opens its
  websocket at its page's own path (less the query string), so the page at that URL
  connects to `ws://127.0.0.1:8080/<token>` and carries the token with no change to the
  client. A request without it (page or websocket) is refused.
- **The Origin check**: a request whose `Origin` is not the server's own address is
  refused: another site's page, or one reached through a DNS name rebound to this
  machine. Browsers always send `Origin` with a websocket and no page can set it; a
  client without one is not a browser, and the token still applies to it.

A refusal is HTTP 403 during the handshake, before any state is sent. viser has no hook
for this, so `guard` wraps the `process_request` hook of this one server's websockets
listener, found by its event loop; other servers in the process are untouched.
Connections that opened before the guard was in place are cut. The same hook holds the
admitted websockets to the connection budget (`workbench.ui.budget`): too many tabs or
too many handshakes at once are refused with HTTP 503, and each connection's incoming
messages are read no faster than its budget.
"""

from __future__ import annotations

import asyncio
import dataclasses
import gc
import hmac
import http
import ipaddress
import secrets
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from urllib.parse import urlsplit

import viser
from websockets.asyncio.server import Server, ServerConnection
from websockets.http11 import Request, Response
from websockets.protocol import State

from workbench.ui.budget import REFUSAL_DELAY_S, ConnectionBudget, TokenBucket

ANY_INTERFACE = ("", "0.0.0.0", "::")
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
# A listener on every interface is reached from its own machine through loopback.
LOCAL_NAME_OF = {host: "::1" if ":" in host else "127.0.0.1" for host in ANY_INTERFACE}
DEFAULT_PORTS = {"http": 80, "https": 443}
NO_TOKEN = "The workbench opens only at the address `smpc2rl serve` printed: it carries this launch's access token.\n"
FOREIGN_ORIGIN = "Refused: a page from another site cannot use the workbench.\n"
RETRY_AFTER_S = 2


@dataclass(frozen=True)
class AccessPolicy:
    """The token and the server's own address; `screen` decides on one request."""

    token: str
    host: str
    port: int
    budget: ConnectionBudget = dataclasses.field(default_factory=ConnectionBudget, compare=False)
    # How many page websockets the server holds open now (what the budget's tab limit counts).
    open_websockets: Callable[[], int] = dataclasses.field(default=lambda: 0, compare=False)

    def page_path(self, path: str) -> str | None:
        """The path below the token (what viser serves), or None when the token is not there."""
        path = path.partition("?")[0]
        if not path.startswith("/"):
            return None
        first, _, rest = path[1:].partition("/")
        if not hmac.compare_digest(first.encode(), self.token.encode()):
            return None
        return "/" + rest

    def origin_allowed(self, origin: str | None, host_header: str | None) -> bool:
        """Same-origin: the Origin names this server (any of the loopback names when it
        listens on loopback; the address the browser asked for when it listens everywhere)."""
        if origin is None:
            return True
        try:
            parts = urlsplit(origin)
            port = parts.port or DEFAULT_PORTS.get(parts.scheme)
        except ValueError:
            return False
        if parts.scheme not in DEFAULT_PORTS or parts.hostname is None or port != self.port:
            return False
        if self.host in ANY_INTERFACE:
            return host_header is not None and parts.netloc.lower() == host_header.lower()
        names = {self.host.lower(), *(LOOPBACK_NAMES if _is_loopback(self.host) else ())}
        return parts.hostname.lower() in names

    def screen(self, connection: ServerConnection, request: Request) -> tuple[Response | None, Request]:
        """(a 403 response, or None to let it through; the request as viser should see it)."""
        if not self.origin_allowed(request.headers.get("Origin"), request.headers.get("Host")):
            return connection.respond(http.HTTPStatus.FORBIDDEN, FOREIGN_ORIGIN), request
        below = self.page_path(request.path)
        websocket = "websocket" in request.headers.get("Upgrade", "").lower()
        if below is None or (websocket and below != "/"):
            return connection.respond(http.HTTPStatus.FORBIDDEN, NO_TOKEN), request
        return None, request if websocket else dataclasses.replace(request, path=below)

    def budgeted(self, connection: ServerConnection, open_clients: int) -> Response | None:
        """A 503 when the budget refuses one more websocket; else its reads are metered."""
        reason = self.budget.admit(open_clients)
        if reason is not None:
            refusal = connection.respond(http.HTTPStatus.SERVICE_UNAVAILABLE, f"Refused for now: {reason}.\n")
            refusal.headers["Retry-After"] = str(RETRY_AFTER_S)
            return refusal
        _meter_reads(connection, self.budget.messages())
        return None


def new_token() -> str:
    return secrets.token_urlsafe(24)


PageAnswer = Callable[[Response | None], Response | None]


def guard(
    server: viser.ViserServer,
    token: str | None = None,
    budget: ConnectionBudget | None = None,
    page_answer: PageAnswer | None = None,
) -> AccessPolicy:
    """Screen every request to `server` from now on, and cut any connection already open.
    `page_answer(response)`: what to send instead of viser's `response` to a page request
    (not a websocket's), for what the page adds to viser's files (`workbench.ui.frame_cap`).
    It only ever sees requests the screen admitted: a refusal is sent before it runs."""
    loop = server._websock_server._background_event_loop
    listener = _listener(loop)
    policy = AccessPolicy(
        token or new_token(),
        server.get_host(),
        server.get_port(),
        budget or ConnectionBudget(),
        open_websockets=lambda: _open_websockets(listener),
    )
    installed: Future[None] = Future()

    def install() -> None:  # on the server's event loop, so no connection is half-way through
        try:
            original = listener.process_request

            async def process_request(connection: ServerConnection, request: Request):
                refusal, request = policy.screen(connection, request)
                if refusal is None and "websocket" in request.headers.get("Upgrade", "").lower():
                    refusal = policy.budgeted(connection, _open_websockets(listener))
                    if refusal is not None:  # answered late: a hammering client slows down
                        await asyncio.sleep(REFUSAL_DELAY_S)
                if refusal is not None:
                    return refusal
                answer = original(connection, request) if original is not None else None
                if page_answer is not None and "websocket" not in request.headers.get("Upgrade", "").lower():
                    answer = page_answer(answer)
                return answer

            listener.process_request = process_request
            for connection in list(listener.handlers):  # opened unscreened
                connection.transport.abort()
            installed.set_result(None)
        except Exception as error:
            installed.set_exception(error)

    loop.call_soon_threadsafe(install)
    installed.result(timeout=30)
    return policy


def _open_websockets(listener: Server) -> int:
    """Websockets accepted and not closed, counting those whose handshake is still being sent.
    A tab that closed with messages still unread counts until they are read (its reads are
    metered), so a flooding tab holds its place a while after it goes."""
    return sum(
        1
        for connection in list(listener.handlers)
        if connection.response is not None
        and connection.response.status_code == http.HTTPStatus.SWITCHING_PROTOCOLS
        and connection.state is not State.CLOSED
    )


def _meter_reads(connection: ServerConnection, bucket: TokenBucket) -> None:
    """viser reads a connection's messages with `recv`: past the bucket, each read waits
    (meanwhile unread frames fill the socket and TCP slows the sender)."""
    receive = connection.recv

    async def recv(*args, **kwargs):
        message = await receive(*args, **kwargs)
        wait_s = bucket.wait_s()
        if wait_s:
            await asyncio.sleep(wait_s)
        return message

    connection.recv = recv


def _listener(loop: object) -> Server:
    """The websockets listener serving on `loop` (viser keeps it in a local of its thread)."""
    found = [item for item in gc.get_objects() if issubclass(type(item), Server) and _serves_on(item, loop)]
    if len(found) != 1:
        raise RuntimeError(
            f"found {len(found)} websocket listeners on the workbench server's event loop, expected 1; "
            "refusing to serve the page without its access check"
        )
    return found[0]


def _serves_on(listener: Server, loop: object) -> bool:
    try:
        return listener.loop is loop
    except AttributeError:  # created, not yet listening
        return False


def _is_loopback(host: str) -> bool:
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
