"""A tab of the workbench page without a browser: viser's websocket handshake, then the
camera message with which a page announces itself (viser counts a client from then on)."""

from __future__ import annotations

import socket

import msgspec
import viser
from polling import PAGE_TIMEOUT_S
from viser._messages import ViewerCameraMessage
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOL = f"viser-v{viser.__version__}"


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def websocket_url(page_url: str) -> str:
    """Where viser's client opens its websocket: the page's address, less query and final slash."""
    return page_url.replace("http://", "ws://").split("?")[0].rstrip("/")


def open_tab(url: str, origin: str | None = None) -> ClientConnection:
    tab = connect(url, subprotocols=[SUBPROTOCOL], origin=origin, open_timeout=PAGE_TIMEOUT_S)
    camera = ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=(-2.0, -3.0, 2.0),
        fov=1.0,
        near=0.01,
        far=100.0,
        image_height=480,
        image_width=640,
        look_at=(0.0, 0.0, 0.0),
        up_direction=(0.0, 0.0, 1.0),
    )
    tab.send(msgspec.msgpack.encode(camera.as_serializable_dict()))
    return tab
