"""The workbench page in a real browser: Debian's Chromium, headless, driven by Playwright.

The server is the real app (real planner thread on MuJoCo, real viser server, real job
processes writing to a temporary `runs/`); the tests act only through the page and
check the effects where they land: the planner's weight tensor, files on disk.
Screenshots go to `$SMPC2RL_TEST_ARTIFACTS` (default `runs/test-artifacts/`).
Every page a test opens is closed when the test ends, pass or fail, so one failing test
leaves the next one a quiet browser; deadlines are sized for a loaded two-core machine.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.workbench.polling import PAGE_TIMEOUT_S, until
from tests.workbench.tiny_training import TINY_TRAINING

playwright = pytest.importorskip("playwright.sync_api")

from workbench.planning.smpc import PlannerConfig  # noqa: E402
from workbench.presets import Preset, load_preset, save_preset  # noqa: E402
from workbench.ui.app import WorkbenchApp  # noqa: E402
from workbench.ui.frame_cap import RATE_ATTRIBUTE, SOFTWARE_PIXEL_RATIO  # noqa: E402

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ROOT = Path(__file__).resolve().parents[3]
ARTIFACTS = Path(os.environ.get("SMPC2RL_TEST_ARTIFACTS", ROOT / "runs" / "test-artifacts"))

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not Path(CHROMIUM).exists(), reason="needs Debian's chromium (the README's test command installs it)"
    ),
]


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[WorkbenchApp]:
    folder = tmp_path_factory.mktemp("workbench")
    presets = folder / "presets"
    presets.mkdir()
    shutil.copy(ROOT / "presets" / "toy_push_cpu.json", presets)
    (presets / "broken.json").write_text('{"name": "broken", "task": "toy_push", "planner": {"samples_per_tile": 0}}')
    app = WorkbenchApp(
        load_preset(presets / "toy_push_cpu.json"),
        port=_free_port(),
        presets_dir=presets,
        runs_dir=folder / "runs",
    )
    app.start()
    try:
        yield app
    finally:
        for job in app.jobs.manager.jobs():
            app.jobs.manager.cancel(job)
        app.stop()


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    with playwright.sync_playwright() as driver:
        chromium = driver.chromium.launch(
            executable_path=CHROMIUM, args=["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]
        )
        try:
            yield chromium
        finally:
            chromium.close()


@pytest.fixture
def open_page(browser: object, app: WorkbenchApp) -> Iterator[Callable[[], object]]:
    """Opens a tab on the workbench, showing the page; every tab is closed at teardown."""
    pages: list[object] = []

    def open_() -> object:
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        pages.append(page)
        page.set_default_timeout(1000 * PAGE_TIMEOUT_S)
        page.goto(app.url)
        page.get_by_text("toy_push", exact=False).first.wait_for()
        return page

    try:
        yield open_
    finally:
        for page in pages:
            page.close()


def _number_input(page: object, label: str) -> object:
    """The number box next to a widget's label (viser labels break names with <wbr>)."""
    row = page.locator("label", has_text=label).first.locator(
        "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]"
    )
    return row.locator("input.mantine-NumberInput-input").first


def _weight(app: WorkbenchApp, index: int) -> float:
    """The weight the planner plans with now (adaptive K may have rebuilt the planner)."""
    return float(app.live.smpc.weights[index])


def _set_number(page: object, label: str, value: float) -> None:
    box = _number_input(page, label)
    box.fill(str(value))
    box.press("Enter")
    box.blur()


def test_page_loads_and_a_slider_edit_reaches_the_planner(app: WorkbenchApp, open_page: Callable[[], object]) -> None:
    page = open_page()
    until(lambda: app.live.plans > 2, PAGE_TIMEOUT_S, "the planner to replan")
    _set_number(page, "puck_to_goal", 12.5)
    index = type(app.live.cost).term_names().index("puck_to_goal")
    until(lambda: abs(_weight(app, index) - 12.5) < 1e-6, PAGE_TIMEOUT_S, "the new weight in the planner")
    plans = app.live.plans
    until(lambda: app.live.plans > plans + 1, PAGE_TIMEOUT_S, "replans with the new weight")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "workbench-toy_push.png"))


def test_two_tabs_show_the_same_settings(app: WorkbenchApp, open_page: Callable[[], object]) -> None:
    first, second = open_page(), open_page()
    _set_number(first, "effort", 0.4)
    until(lambda: _number_input(second, "effort").input_value() == "0.4", PAGE_TIMEOUT_S, "the second tab to follow")
    index = type(app.live.cost).term_names().index("effort")
    until(lambda: abs(_weight(app, index) - 0.4) < 1e-6, PAGE_TIMEOUT_S, "the planner to follow")


# Animation frames the page's own callbacks get within 3 s, per second (a frame past the
# window is not counted: at 1 redraw/s at most 4 fall within it).
FRAMES_PER_S = """new Promise((done) => {
  let frames = 0;
  const started = performance.now();
  const count = (now) => {
    if (now - started >= 3000) return done(frames / 3);
    frames++;
    requestAnimationFrame(count);
  };
  requestAnimationFrame(count);
})"""
RENDERER = """(() => {
  const gl = document.createElement("canvas").getContext("webgl");
  return gl.getParameter(gl.getExtension("WEBGL_debug_renderer_info").UNMASKED_RENDERER_WEBGL);
})()"""
# Callbacks asked for together: one throws, one is cancelled before the frame, one is
# cancelled by an earlier callback of the same frame; the times the others ran at.
ONE_FRAME = """new Promise((done) => {
  const ran = {};
  window.addEventListener("error", (event) => { event.preventDefault(); ran.reported = true; });
  requestAnimationFrame((now) => { ran.first = now; });
  requestAnimationFrame(() => { throw new Error("a callback that fails"); });
  cancelAnimationFrame(requestAnimationFrame((now) => { ran.cancelled = now; }));
  let later = null;
  requestAnimationFrame(() => cancelAnimationFrame(later));
  later = requestAnimationFrame((now) => { ran.cancelled_in_the_frame = now; });
  requestAnimationFrame((now) => { ran.second = now; });
  setTimeout(() => done(ran), 3000);
})"""


def _frames_per_s_at(app: WorkbenchApp, page: object, redraws_per_s: int) -> float:
    _set_number(page, "Redraws/s", redraws_per_s)
    until(lambda: app.render_hz == redraws_per_s, PAGE_TIMEOUT_S, "the new redraw rate")
    page.wait_for_function(
        f"document.querySelector('[{RATE_ATTRIBUTE}=\"{redraws_per_s}\"]') !== null",
        timeout=1000 * PAGE_TIMEOUT_S,
    )
    page.wait_for_timeout(1000)  # the page reads its rate twice a second
    return page.evaluate(FRAMES_PER_S)


def test_drawn_in_software_the_page_draws_no_more_frames_than_its_redraw_rate(
    app: WorkbenchApp, open_page: Callable[[], object]
) -> None:
    page = open_page()
    assert "SwiftShader" in page.evaluate(RENDERER)  # these tests' browser draws in software
    before = app.render_hz
    try:
        capped, free = _frames_per_s_at(app, page, 1), _frames_per_s_at(app, page, 60)
        ran = page.evaluate(ONE_FRAME)
    finally:
        _set_number(page, "Redraws/s", before)
        until(lambda: app.render_hz == before, PAGE_TIMEOUT_S, "the redraw rate back")
    assert capped <= 1.5 < free, (capped, free)
    assert ran.keys() == {"first", "second", "reported"} and ran["first"] == ran["second"], ran


# The scene's canvas (the widest that draws; viser also keeps an empty one over it): its
# backing store's width against its width on screen.
CANVAS_SCALE = """() => {
  const drawing = [...document.querySelectorAll("canvas")].filter((canvas) => canvas.width > 0);
  const canvas = drawing.sort((a, b) => b.clientWidth - a.clientWidth)[0];
  return canvas && canvas.clientWidth ? canvas.width / canvas.clientWidth : 0;
}"""


def test_drawn_in_software_the_scene_has_half_the_pixel_ratio(
    app: WorkbenchApp, open_page: Callable[[], object]
) -> None:
    page = open_page()
    assert "SwiftShader" in page.evaluate(RENDERER)
    assert f"fixedDpr={SOFTWARE_PIXEL_RATIO}" in page.url  # the tests' display has ratio 1
    page.wait_for_function(CANVAS_SCALE, timeout=1000 * PAGE_TIMEOUT_S)
    # without it viser keeps its canvas between 0.75 and 1 of the display's ratio
    assert page.evaluate(CANVAS_SCALE) == pytest.approx(SOFTWARE_PIXEL_RATIO, abs=0.01)


def test_freeze_writes_a_content_hashed_preset(app: WorkbenchApp, open_page: Callable[[], object]) -> None:
    page = open_page()
    _set_number(page, "pusher_behind_puck", 3.0)
    until(lambda: app.live.cost.pusher_behind_puck == 3.0, PAGE_TIMEOUT_S, "the edit")
    page.get_by_role("button", name="Freeze preset").click()
    path = until(lambda: app.frozen, PAGE_TIMEOUT_S, "a frozen preset")
    saved = json.loads(Path(path).read_text())
    assert saved["weights"]["pusher_behind_puck"] == 3.0
    assert Path(path).name.startswith("toy_push_tuned-")
    page.get_by_text("Frozen:", exact=False).first.wait_for()


def test_a_broken_preset_shows_an_error_in_the_page(app: WorkbenchApp, open_page: Callable[[], object]) -> None:
    page = open_page()
    page.get_by_role("button", name="Refresh list").click()
    row = page.locator("label", has_text="Load").first.locator(
        "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]"
    )
    row.locator("input").first.click()
    page.get_by_role("option", name="broken.json").click()
    message = page.locator("p", has_text="Cannot load broken.json").first
    message.wait_for()
    assert "samples_per_tile" in message.inner_text()
    plans = app.live.plans
    until(lambda: app.live.plans > plans, PAGE_TIMEOUT_S, "planning to go on")


def test_collect_button_starts_a_job_whose_progress_advances(
    app: WorkbenchApp, open_page: Callable[[], object]
) -> None:
    page = open_page()
    _set_number(page, "Samples to collect", 400)
    _set_number(page, "Tiles", 4)
    page.get_by_role("button", name="Collect").click()
    job = until(lambda: app.jobs.manager.jobs(), PAGE_TIMEOUT_S, "a job folder")[-1]
    assert job.kind == "collect" and "--dataset-samples" in job.args and "400" in job.args
    page.get_by_text(job.id, exact=False).first.wait_for()
    progress = Path(job.output) / "progress.json"
    started = until(lambda: progress.exists() and json.loads(progress.read_text())["done"] > 0, 120, "progress")
    assert started
    before = json.loads(progress.read_text())["done"]
    until(
        lambda: json.loads(progress.read_text())["done"] > before or app.jobs.manager.progress(job).state == "done",
        120,
        "more samples",
    )
    page.locator("p", has_text="/400").first.wait_for()  # the job panel's count
    page.screenshot(path=str(ARTIFACTS / "workbench-collect-job.png"))


def test_a_trained_policy_plays_beside_its_teacher_and_the_table_fills(
    app: WorkbenchApp, open_page: Callable[[], object]
) -> None:
    """A Train job of a few steps (`smpc2rl train`, no expert data), opened in the Compare
    panel from its job panel, played against the live settings on two episodes."""
    planner = PlannerConfig(samples_per_tile=16, horizon_steps=20)
    preset = save_preset(
        Preset(name="toy_compare_page", task="toy_push", planner=planner, training=TINY_TRAINING), app.presets.folder
    )
    manager = app.jobs.manager
    folder = manager.next_folder("train", preset.stem)
    args = ["train", "--preset", str(preset), "--no-expert", "--steps", "20", "--out", str(folder / "run")]
    job = manager.launch("train", folder, args, folder / "run", 20)
    page = open_page()
    page.get_by_text(job.id, exact=False).first.wait_for()
    until(lambda: manager.progress(job).state == "done", PAGE_TIMEOUT_S, "the training job")
    page.get_by_role("button", name="Compare with the teacher").first.click()  # enabled once the job is done
    run = f"{folder.name}/run/"
    until(lambda: app.compare.choice.value.startswith(run), PAGE_TIMEOUT_S, "the run selected in the Compare panel")
    _set_number(page, "Episodes to compare", 2)
    until(lambda: app.compare.episodes.value == 2, PAGE_TIMEOUT_S, "the episode count")
    page.get_by_role("button", name="Start", exact=True).click()
    until(lambda: app.live.paused, PAGE_TIMEOUT_S, "the live planner to pause")
    page.get_by_text("teacher (ghost)", exact=False).first.wait_for()  # a pair playing in the scene
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "workbench-compare.png"))
    page.get_by_text("Done: 2 episodes", exact=False).first.wait_for()
    page.locator("strong", has_text="2 episodes").first.wait_for()  # the table's head
    assert page.locator("td", has_text="policy").count() >= 1 and len(app.compare.pairs) == 2
    until(lambda: not app.live.paused, PAGE_TIMEOUT_S, "the live planner to resume")
    plans = app.live.plans
    until(lambda: app.live.plans > plans, PAGE_TIMEOUT_S, "live replans again")


def test_a_page_from_another_site_cannot_open_the_websocket(
    app: WorkbenchApp, browser: object, open_page: Callable[[], object]
) -> None:
    """Another site here is a page on another local port (Chromium itself keeps public sites
    off loopback); it is refused even knowing the token, while a server without the check
    lets it in."""
    import threading
    from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

    import viser

    class OtherSite(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.end_headers()
            self.wfile.write(b"<p>another site</p>")

        def log_message(self, *args: object) -> None:
            pass

    open_page()  # the printed URL opens the page
    site = ThreadingHTTPServer(("127.0.0.1", 0), OtherSite)
    threading.Thread(target=site.serve_forever, daemon=True).start()
    unchecked = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    page = browser.new_page()
    try:
        page.goto(f"http://127.0.0.1:{site.server_port}/")
        outcome = """([url, protocol]) => new Promise((resolve) => {
            const socket = new WebSocket(url, [protocol]);
            socket.onopen = () => { resolve("open"); socket.close(); };
            socket.onclose = (event) => resolve(`closed ${event.code}`);
        })"""
        protocol = f"viser-v{viser.__version__}"
        assert page.evaluate(outcome, [f"ws://127.0.0.1:{unchecked.get_port()}", protocol]) == "open"
        websocket = app.url.replace("http://", "ws://").rstrip("/")
        assert page.evaluate(outcome, [websocket, protocol]) == "closed 1006"  # refused in the handshake
    finally:
        page.close()
        unchecked.stop()
        site.shutdown()
