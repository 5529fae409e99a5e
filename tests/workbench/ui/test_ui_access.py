"""Who can use the workbench page, and which files it can touch, without a browser.

A plain websocket client stands in for a tab (viser's subprotocol, and the Origin a
browser would send); the server is the real viser server with the real access check.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest
import viser
from websockets.exceptions import ConnectionClosed, InvalidStatus

from tests.workbench.polling import PAGE_TIMEOUT_S, until
from tests.workbench.tabs import free_port, open_tab, websocket_url
from workbench.cli.serve import serve
from workbench.planning.sim_spec import SimSpec
from workbench.presets import load_preset, shipped_presets_folder
from workbench.ui.access import AccessPolicy, guard
from workbench.ui.app import WorkbenchApp
from workbench.ui.frame_cap import script

ROOT = Path(__file__).resolve().parents[3]
PRESET = ROOT / "presets" / "toy_push_cpu.json"


def _refused(url: str, origin: str | None = None) -> int:
    with pytest.raises(InvalidStatus) as refusal:
        open_tab(url, origin).close()
    return refusal.value.response.status_code


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[WorkbenchApp]:
    """The page's server, its planner not started: the access check does not need it."""
    folder = tmp_path_factory.mktemp("access")
    presets = folder / "presets"
    presets.mkdir()
    app = WorkbenchApp(load_preset(PRESET), port=free_port(), presets_dir=presets, runs_dir=folder / "runs")
    try:
        yield app
    finally:
        app.tune.stop()
        app.server.stop()


def test_the_printed_url_opens_the_page_and_its_websocket(app: WorkbenchApp) -> None:
    assert re.fullmatch(rf"http://127\.0\.0\.1:{app.port}/[A-Za-z0-9_-]{{32}}/", app.url)
    with urllib.request.urlopen(app.url, timeout=PAGE_TIMEOUT_S) as page:
        assert page.status == 200 and b"<html" in page.read()
    with open_tab(websocket_url(app.url), origin=f"http://127.0.0.1:{app.port}") as tab:
        assert tab.recv(timeout=PAGE_TIMEOUT_S)  # the page's state arrives
    with open_tab(websocket_url(app.url), origin=f"http://localhost:{app.port}") as tab:
        assert tab.recv(timeout=PAGE_TIMEOUT_S)


def test_the_page_carries_the_frame_cap_first_at_its_redraw_rate(app: WorkbenchApp) -> None:
    """The cap must run before viser's scripts request their first frame; the page is
    sent whole whether or not the browser accepts gzip."""
    for encoding in ("gzip", "identity"):
        request = urllib.request.Request(app.url, headers={"Accept-Encoding": encoding})
        with urllib.request.urlopen(request, timeout=PAGE_TIMEOUT_S) as page:
            html = page.read().decode()
            assert page.headers.get("Content-Encoding") is None
            assert page.headers.get_all("Content-Length") == [str(len(html.encode()))]
        assert html.index("<script") == html.index(f"<script>{script(app.render_hz)}</script>")


def test_a_websocket_from_a_foreign_origin_is_refused(app: WorkbenchApp) -> None:
    url = websocket_url(app.url)
    assert _refused(url, origin="http://evil.example") == 403
    assert _refused(url, origin=f"http://evil.example:{app.port}") == 403  # a DNS name rebound to 127.0.0.1
    assert _refused(url, origin="http://127.0.0.1:1") == 403  # another server on this machine
    assert _refused(url, origin="null") == 403
    assert not app.server.get_clients()


def test_a_client_without_the_token_is_refused(app: WorkbenchApp) -> None:
    base = f"ws://127.0.0.1:{app.port}"
    assert _refused(base) == 403
    assert _refused(f"{base}/") == 403
    assert _refused(f"{base}/{'x' * len(app.access.token)}") == 403
    assert _refused(f"{base}/{app.access.token}/deeper") == 403
    assert _refused(f"{base}/?websocket={websocket_url(app.url)}") == 403
    with pytest.raises(urllib.error.HTTPError) as page:
        urllib.request.urlopen(f"http://127.0.0.1:{app.port}/", timeout=PAGE_TIMEOUT_S)
    assert page.value.code == 403 and b"smpc2rl serve" in page.value.read()
    assert not app.server.get_clients()


def test_a_preset_outside_the_presets_folder_is_refused_without_saying_whether_it_exists(
    app: WorkbenchApp, tmp_path: Path
) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    evil = outside / "evil.json"
    evil.write_text(PRESET.read_text())
    (app.presets.folder / "link.json").symlink_to(evil)
    relative = os.path.relpath(evil, app.presets.folder)
    names = [str(evil), str(relative), "/etc/hostname", "/nonexistent.json", "../nonexistent.json", "link.json"]
    messages = set()
    for name in names:
        app.presets.load(name)
        messages.add(app.presets.message.content)
        assert app.frozen is None
    assert len(messages) == 1 and "Not loaded" in messages.pop()
    assert "link.json" not in app.presets._options()


def test_the_load_list_offers_the_shipped_presets_and_a_users_file_of_the_same_name_wins(app: WorkbenchApp) -> None:
    shipped = sorted(path.name for path in shipped_presets_folder().glob("*.json"))
    assert set(shipped) <= set(app.presets._options())  # the same list from any working directory
    app.presets.load("toy_push_default.json")
    assert app.frozen == shipped_presets_folder().resolve() / "toy_push_default.json"
    own = app.presets.folder / "toy_push_default.json"
    own.write_text(PRESET.read_text())
    try:
        app.presets.load("toy_push_default.json")
        assert app.frozen == own.resolve()
    finally:
        own.unlink()
        app.frozen = None


def test_an_export_format_the_dropdown_does_not_offer_is_refused(app: WorkbenchApp) -> None:
    app.jobs.format.value = "../../../evil"
    try:
        assert app.jobs.export() is None
        assert "Not exported" in app.jobs.message.content
        assert not app.jobs.manager.jobs()
    finally:
        app.jobs.format.value = "npz"


def test_origins_that_name_the_server_itself() -> None:
    loopback = AccessPolicy("t", "127.0.0.1", 8080)
    assert loopback.origin_allowed(None, None)  # not a browser: the token decides
    assert loopback.origin_allowed("http://localhost:8080", "localhost:8080")
    assert loopback.origin_allowed("http://[::1]:8080", None)
    assert not loopback.origin_allowed("http://127.0.0.1:8081", None)
    assert not loopback.origin_allowed("http://127.0.0.1", None)
    assert not loopback.origin_allowed("file://", None)
    everywhere = AccessPolicy("t", "0.0.0.0", 8080)
    assert everywhere.origin_allowed("http://10.0.0.5:8080", "10.0.0.5:8080")
    assert not everywhere.origin_allowed("http://evil.example:8080", "10.0.0.5:8080")


def test_connections_opened_before_the_guard_are_cut_and_other_servers_are_untouched() -> None:
    guarded = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    other = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        early = open_tab(f"ws://127.0.0.1:{guarded.get_port()}")
        guard(guarded)
        with pytest.raises(ConnectionClosed):
            while True:
                early.recv(timeout=PAGE_TIMEOUT_S)
        assert _refused(f"ws://127.0.0.1:{guarded.get_port()}") == 403
        with open_tab(f"ws://127.0.0.1:{other.get_port()}", origin="http://anywhere.example") as tab:
            assert tab.recv(timeout=PAGE_TIMEOUT_S)
    finally:
        guarded.stop()
        other.stop()


def test_serve_on_a_taken_port_says_which_port_it_bound(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        serve(PRESET, SimSpec("mujoco"), "127.0.0.1", port, seconds=0.5)
    out = capsys.readouterr().out
    bound = re.search(r"http://127\.0\.0\.1:(\d+)/[A-Za-z0-9_-]+/", out)
    assert bound and int(bound.group(1)) != port
    assert f"port {port} is not available; serving on port {bound.group(1)} instead" in out


def test_serve_on_every_interface_prints_a_loopback_and_a_remote_address_both_locked_by_the_token() -> None:
    """`serve --host 0.0.0.0`: this machine's browser opens the loopback address (browsers
    refuse 0.0.0.0), another machine the host-name one, with the same token; without the
    token the page is refused. (Fetched through loopback: whether this host's name
    reaches it is the network's business, not the page's.)"""
    port = free_port()
    command = [sys.executable, "-m", "workbench.cli", "serve", "--preset", str(PRESET), "--host", "0.0.0.0",
               "--port", str(port), "--seconds", "60"]  # fmt: skip
    with subprocess.Popen(command, stdout=subprocess.PIPE, text=True) as server:
        try:
            printed = _lines_until(server, "SSH port forward", PAGE_TIMEOUT_S)
            local = re.search(r"smpc2rl workbench: (http://127\.0\.0\.1:(\d+)/([A-Za-z0-9_-]+)/)", printed)
            assert local, printed
            bound, token = local.group(2), local.group(3)
            assert f"from another machine: http://{socket.gethostname()}:{bound}/{token}/" in printed
            with urllib.request.urlopen(local.group(1), timeout=PAGE_TIMEOUT_S) as page:
                assert page.status == 200
            with pytest.raises(urllib.error.HTTPError) as refusal:
                urllib.request.urlopen(f"http://127.0.0.1:{bound}/", timeout=PAGE_TIMEOUT_S)
            assert refusal.value.code == 403
        finally:
            server.terminate()


def _lines_until(process: subprocess.Popen, marker: str, timeout_s: float) -> str:
    """What the process printed up to the line holding `marker`, or a failure after `timeout_s`."""
    printed: list[str] = []
    threading.Thread(target=lambda: printed.extend(process.stdout), daemon=True).start()
    until(lambda: marker in "".join(printed), timeout_s, f"a {marker!r} line from serve")
    return "".join(printed)
