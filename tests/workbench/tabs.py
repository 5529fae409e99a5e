"""A tab of the workbench page without a browser: viser's websocket handshake, then the
camera message with which a page announces itself (viser counts a client from then on)."""

from __future__ import annotations

import socket

import msgspec
from websockets.sync.client import ClientConnection, connect

from tests.workbench.polling import PAGE_TIMEOUT_S
from workbench.benches.load_clients import CAMERA, SUBPROTOCOL


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def websocket_url(page_url: str) -> str:
    """Where viser's client opens its websocket: the page's address, less query and final slash."""
    return page_url.replace("http://", "ws://").split("?")[0].rstrip("/")


def open_tab(url: str, origin: str | None = None) -> ClientConnection:
    tab = connect(url, subprotocols=[SUBPROTOCOL], origin=origin, open_timeout=PAGE_TIMEOUT_S)
    tab.send(msgspec.msgpack.encode(CAMERA.as_serializable_dict()))
    return tab
