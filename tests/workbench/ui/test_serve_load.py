"""The page under load: many tabs, connection churn, a slider flood, the connection budget.

The server is the real page on loopback, its planner running; the tabs are
`workbench.benches.load_clients` in a child process (so the memory and objects counted
here are the server's), as `smpc2rl bench serve-load` drives them.
"""

from __future__ import annotations

import gc
import json
import logging
from collections.abc import Iterator
from pathlib import Path

import pytest
from websockets.exceptions import InvalidStatus

from tests.workbench.polling import PAGE_TIMEOUT_S, until
from tests.workbench.tabs import open_tab, websocket_url
from workbench.benches.serve_load import (
    bench_serve_soak,
    churn_phase,
    heap_in_use_mb,
    hold_phase,
    resident_mb,
    second_half_growth,
    start_app,
)
from workbench.cli.main import main
from workbench.ui.app import WorkbenchApp
from workbench.ui.budget import LOG_EVERY_S, ConnectionBudget
from workbench.ui.heap import QUIET_S

ROOT = Path(__file__).resolve().parents[3]
PRESET = ROOT / "presets" / "toy_push_cpu.json"
# The churn test's handshakes all go through: it measures what a connection leaves behind.
UNMETERED_PER_S = 1e6
CHURN_CYCLES = 200
# Objects a closed connection may leave behind on average (unfixed: ~200, in reference
# cycles that only a rare full collection frees).
OBJECTS_PER_CYCLE = 2
# Memory a second churn may add once the page cleaned up: the first reaches the
# allocator's high-water mark. In use (what a leak grows), and resident (which also
# holds what the allocator keeps for itself; 0.5-7 MB measured, most when the whole
# suite ran before it in the same process).
IN_USE_GROWTH_MB = 1.0
CHURN_GROWTH_MB = 12.0


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[WorkbenchApp]:
    folder = tmp_path_factory.mktemp("load")
    app = start_app(PRESET, folder, budget=ConnectionBudget(handshakes_per_s=UNMETERED_PER_S))
    hold_phase(app, 1, 3.0)  # warm-up: first plans, the page's state built
    try:
        yield app
    finally:
        app.stop()


def test_twenty_tabs_all_get_scene_updates_while_the_planner_keeps_planning(app: WorkbenchApp) -> None:
    held = hold_phase(app, 20, 6.0)
    assert held["clients_with_scene_updates"] == 20 and held["clients_closed_early"] == 0
    assert held["worst_client_gap_s"] < 2.0
    assert held["replans_per_s"] > 0.5


def test_closed_connections_leave_no_garbage_and_their_memory_goes_back(app: WorkbenchApp) -> None:
    _churn_and_clean_up(app)  # the allocator's high-water mark for this churn, reached once
    objects, memory, in_use = len(gc.get_objects()), resident_mb(), heap_in_use_mb()
    _churn_and_clean_up(app)
    assert len(gc.get_objects()) - objects < OBJECTS_PER_CYCLE * CHURN_CYCLES
    if in_use is not None:
        assert heap_in_use_mb() - in_use < IN_USE_GROWTH_MB
    assert resident_mb() - memory < CHURN_GROWTH_MB


def _churn_and_clean_up(app: WorkbenchApp) -> None:
    trims = app.heap.trims
    churn = churn_phase(app, CHURN_CYCLES, 20, 30.0)
    assert churn["opened"] == CHURN_CYCLES
    until(lambda: app.heap.trims > trims, 10 * QUIET_S, "the page's clean-up after the churn")


def test_the_tab_past_the_budget_is_refused_and_one_is_admitted_once_a_tab_closes(app: WorkbenchApp) -> None:
    budget, url = app.access.budget, websocket_url(app.url)
    until(lambda: app.access.open_websockets() == 0, PAGE_TIMEOUT_S, "the earlier tests' tabs closed on the server")
    allowed = budget.max_clients
    budget.max_clients = 3
    tabs: list = []
    try:
        for _ in range(3):
            tabs.append(open_tab(url))
        for tab in tabs:
            assert tab.recv(timeout=PAGE_TIMEOUT_S)
        with pytest.raises(InvalidStatus) as refusal:
            open_tab(url).close()
        assert refusal.value.response.status_code == 503
        assert b"at most 3" in refusal.value.response.body
        tabs.pop().close()
        until(lambda: _admitted(url), PAGE_TIMEOUT_S, "a tab admitted once one closed")
    finally:
        budget.max_clients = allowed
        for tab in tabs:
            tab.close()


def _admitted(url: str) -> bool:
    try:
        open_tab(url).close()
    except InvalidStatus:
        return False
    return True


def test_a_slider_flood_and_dropped_connections_do_not_stall_another_tab(app: WorkbenchApp) -> None:
    budget = app.access.budget
    slider = next(iter(app.weight_widgets.values()))
    handled = []
    slider.on_update(lambda _: handled.append(1))
    seconds = 6.0
    flooded = hold_phase(app, 2, seconds, flood_per_s=1000.0)
    assert flooded["flood_sent"] > 2000 and flooded["dropped_mid_frame"] > 5
    assert flooded["clients_with_scene_updates"] == 2 and flooded["worst_client_gap_s"] < 2.0
    assert flooded["replans_per_s"] > 0.5
    # The flooding tab's messages were read at its budget's pace, not at 1,000/s.
    assert len(handled) <= budget.message_burst + budget.messages_per_s * (seconds + 2.0)


def test_handshakes_past_the_burst_are_refused_until_the_bucket_refills(caplog: pytest.LogCaptureFixture) -> None:
    now = [0.0]
    budget = ConnectionBudget(max_clients=10, handshakes_per_s=2.0, handshake_burst=3, clock=lambda: now[0])
    with caplog.at_level(logging.WARNING, logger="smpc2rl.workbench"):
        assert [budget.admit(0) for _ in range(3)] == [None] * 3
        assert "at most 2 per second" in budget.admit(0)
        assert budget.admit(0) is not None  # refused again: one line for both
        now[0] += 0.5
        assert budget.admit(0) is None
        assert budget.admit(10) == "10 tabs are open, at most 10"
        now[0] += LOG_EVERY_S
        budget.admit(10)
    lines = [record.getMessage() for record in caplog.records]
    assert len(lines) == 2 and "2 more refused since the last line" in lines[1]
    assert (budget.admitted, budget.refused) == (4, 4)


def test_queued_weight_edits_collapse_to_the_latest(tmp_path: Path) -> None:
    from workbench.presets import load_preset

    app = WorkbenchApp(load_preset(PRESET), port=0, presets_dir=tmp_path, runs_dir=tmp_path / "runs")
    try:  # the planner is not started: edits wait in its queue
        name = next(iter(app.weight_widgets))
        for step in range(100):
            app.live.set_weights({name: 1.0 + step / 100})
        app.live.reset(randomize=False)
        app.live.set_weights({name: 3.0})
        assert len(app.live._pending) == 2
        app.live._apply_pending()
        assert getattr(app.live.smpc.cost, name) == pytest.approx(3.0)
    finally:
        app.tune.stop()
        app.server.stop()


@pytest.mark.slow
def test_a_soak_with_a_slider_moved_every_second_grows_nothing_and_logs_nothing() -> None:
    row = bench_serve_soak(PRESET, 60.0, None)
    assert row["errors_logged"] == 0, row["first_errors"]
    assert row["slider_moves"] >= 50 and row["clients_with_scene_updates"] == 1
    assert row["threads_end"] - row["threads_start"] <= 2
    assert row["resident_mb_end"] - row["resident_mb_start"] < 10.0
    assert len(row["memory_trace"]) >= 3 and row["second_half_growth"]["resident_mb"] < 5.0


def test_the_soak_tells_a_warm_up_from_a_leak_by_its_second_half() -> None:
    warm_up = [(0.0, 350.0, 260.0), (300.0, 380.0, 270.0), (600.0, 380.5, 270.0)]
    assert second_half_growth(warm_up) == {
        "resident_mb": 0.5, "resident_mb_per_10_min": 1.0, "heap_mb": 0.0, "heap_mb_per_10_min": 0.0,
    }  # fmt: skip
    leak = [(0.0, 350.0, None), (100.0, 360.0, None), (200.0, 370.0, None), (400.0, 390.0, None)]
    growth = second_half_growth(leak)  # the middle point nearest 200 s: 20 MB over 200 s
    assert growth["resident_mb"] == 20.0 and growth["resident_mb_per_10_min"] == 60.0 and growth["heap_mb"] is None
    assert second_half_growth([(0.0, 350.0, None)])["resident_mb"] is None


@pytest.mark.slow
def test_the_serve_load_command_writes_one_row_per_preset_with_every_phase(tmp_path: Path) -> None:
    out = tmp_path / "load.jsonl"
    command = "bench serve-load --presets toy_push_cpu --clients 4 --cycles 40 --seconds 2"
    main([*command.split(), "--out", str(out)])
    (row,) = [json.loads(line) for line in out.read_text().splitlines()]
    for phase in ("one_client", "many_clients", "many_clients_after_burst", "flood"):
        assert row[phase]["clients_with_scene_updates"] == row[phase]["clients"] > 0
    assert row["burst"]["opened"] + row["burst"]["refused"] == 40
    assert row["churn_unmetered"]["opened"] == 40 and row["churn_unmetered"]["heap_trims"] >= 3
