"""The workbench server without a browser: it rests while no tab is open and wakes for one.

A plain websocket client stands in for a tab: viser's handshake, then the camera message
with which a page announces itself.
"""

from __future__ import annotations

import socket
import time
from pathlib import Path

import msgspec
import viser
from polling import PAGE_TIMEOUT_S, until
from viser._messages import ViewerCameraMessage
from websockets.sync.client import ClientConnection, connect

from workbench.presets import load_preset
from workbench.ui.app import WorkbenchApp

PRESET = Path(__file__).resolve().parents[2] / "presets" / "toy_push_cpu.json"


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _tab(app: WorkbenchApp) -> ClientConnection:
    tab = connect(app.url.replace("http://", "ws://"), subprotocols=[f"viser-v{viser.__version__}"])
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


def test_the_planner_rests_without_a_tab_and_plans_while_one_is_open(tmp_path: Path) -> None:
    app = WorkbenchApp(load_preset(PRESET), port=_free_port(), presets_dir=tmp_path, runs_dir=tmp_path / "runs")
    assert app.shadows is False  # the CPU backend draws a light scene
    app.start()
    try:
        until(lambda: app.live.idle, PAGE_TIMEOUT_S, "the planner to rest with no tab open")
        with _tab(app):
            until(lambda: not app.live.idle, PAGE_TIMEOUT_S, "the planner to wake for a tab")
            plans = app.live.plans
            until(lambda: app.live.plans > plans + 2, PAGE_TIMEOUT_S, "replans while the tab is open")
        until(lambda: app.live.idle, PAGE_TIMEOUT_S, "the planner to rest again once the tab closed")
        resting = app.live.plans
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:  # at most the replan in flight finishes
            assert app.live.plans <= resting + 1
            time.sleep(0.05)
    finally:
        app.stop()
