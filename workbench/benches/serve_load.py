"""`smpc2rl bench serve-load` and `serve-soak`: the page under many tabs, churn, floods and time.

The workbench runs in this process on loopback as `serve` runs it, except that K is
fixed (no adaptive K), so that replans per second compare across phases; the tabs run
in a child process (`workbench.benches.load_clients`), so the memory and threads read
from /proc/self/status are the server's. While each phase runs, a sampler records the
server's resident memory, its thread count and the time of every replan (`live.plans`),
whose longest gap says whether connection handling starved the planner.

serve-load, per preset, with the page's connection budget (`workbench.ui.budget`): one
tab (the baseline); N tabs; C connect/disconnect cycles in bursts of N (most refused
past the budget's burst); N tabs again; then N tabs while one more floods a cost-weight
slider and another keeps dropping connections halfway through a frame. Then, on a fresh
page whose handshakes are not metered, C cycles that all go through: the memory they
leave behind once the page has cleaned up (`workbench.ui.heap`), resident and in use by
the C allocator. Each phase is bounded by its seconds (or its cycle count). serve-soak:
one tab moving a slider every second for S seconds; memory and threads at the start and
the end, and anything logged at warning level or above, or printed as a traceback. The
soak also keeps a memory trace (resident and the C heap in use, every `TRACE_S`) and
reports the growth over its second half: a page that warms up (allocator high-water
marks, caches filled once) grows early and then stays flat, while a leak grows in
proportion to time, so only the second half's growth rate says which it is.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import io
import json
import logging
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from workbench.benches.sim import append_row
from workbench.presets import load_preset
from workbench.ui.app import WorkbenchApp
from workbench.ui.budget import ConnectionBudget
from workbench.ui.heap import QUIET_S

SAMPLE_S = 0.02
# The unmetered churn: handshakes as fast as the tabs make them (memory, not the budget).
UNMETERED_PER_S = 1e6
QUIET_WAIT_S = 2 * QUIET_S + 1.0  # for the page's heap trim after the churn
CHURN_ROUNDS = 3
CLIENT_TIMEOUT_MARGIN_S = 120.0  # beyond a phase's own seconds: handshakes on a loaded machine
TRACE_S = 30.0  # the soak's memory trace: one point per this many seconds


def resident_mb() -> float:
    """This process's resident memory (VmRSS), in MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks")
    ]


def heap_in_use_mb() -> float | None:
    """Bytes the C allocator has handed out and not had back (glibc's mallinfo2), in MB:
    what a leak grows, unlike the resident memory, which also holds freed pieces the
    allocator keeps. None off glibc."""
    try:
        mallinfo2 = ctypes.CDLL(ctypes.util.find_library("c")).mallinfo2
    except (OSError, AttributeError, TypeError):
        return None
    mallinfo2.restype = _MallInfo2
    info = mallinfo2()
    return (info.uordblks + info.hblkhd) / 2**20


@dataclass
class Sampled:
    """What the server did during one phase."""

    seconds: float = 0.0
    replans: int = 0
    worst_replan_gap_s: float = 0.0
    resident_mb_start: float = 0.0
    resident_mb_end: float = 0.0
    resident_mb_peak: float = 0.0
    threads_peak: int = 0
    # (seconds since the start, resident MB, C heap in use MB or None), every TRACE_S
    memory_trace: list[tuple[float, float, float | None]] = field(default_factory=list)

    @property
    def replans_per_s(self) -> float:
        return self.replans / self.seconds if self.seconds else 0.0


@dataclass
class _Sampler:
    app: WorkbenchApp
    result: Sampled = field(default_factory=Sampled)
    _stop: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        plans, started = self.app.live.plans, time.monotonic()
        last_replan = started
        self.result.resident_mb_start = self.result.resident_mb_peak = resident_mb()
        self._trace(0.0)
        next_trace = started + TRACE_S
        while not self._stop.wait(SAMPLE_S):
            now = time.monotonic()
            if now >= next_trace:
                self._trace(now - started)
                next_trace += TRACE_S
            if self.app.live.plans != plans:
                self.result.replans += self.app.live.plans - plans
                plans, last_replan = self.app.live.plans, now
            self.result.worst_replan_gap_s = max(self.result.worst_replan_gap_s, now - last_replan)
            self.result.resident_mb_peak = max(self.result.resident_mb_peak, resident_mb())
            self.result.threads_peak = max(self.result.threads_peak, threading.active_count())
        self.result.seconds = time.monotonic() - started
        self.result.resident_mb_end = resident_mb()
        self._trace(self.result.seconds)

    def _trace(self, at_s: float) -> None:
        self.result.memory_trace.append((round(at_s, 1), round(resident_mb(), 1), _rounded(heap_in_use_mb())))


def _rounded(value: float | None) -> float | None:
    return None if value is None else round(value, 1)


def second_half_growth(trace: list[tuple[float, float, float | None]]) -> dict[str, float | None]:
    """Resident and heap-in-use growth from the trace's point nearest its middle to its end,
    in MB and in MB per 10 minutes (the leak rate; 0 for a page that only warmed up)."""
    if len(trace) < 2:
        return {"resident_mb": None, "resident_mb_per_10_min": None, "heap_mb": None, "heap_mb_per_10_min": None}
    end = trace[-1]
    middle = min(trace[:-1], key=lambda point: abs(point[0] - end[0] / 2))
    span_s = end[0] - middle[0]
    resident = end[1] - middle[1]
    heap = None if end[2] is None or middle[2] is None else end[2] - middle[2]
    per_10_min = 600.0 / span_s if span_s > 0 else 0.0
    return {
        "resident_mb": round(resident, 1),
        "resident_mb_per_10_min": round(resident * per_10_min, 2),
        "heap_mb": None if heap is None else round(heap, 1),
        "heap_mb_per_10_min": None if heap is None else round(heap * per_10_min, 2),
    }


@contextlib.contextmanager
def sampled(app: WorkbenchApp) -> Iterator[Sampled]:
    sampler = _Sampler(app)
    thread = threading.Thread(target=sampler.run, name="bench-sampler", daemon=True)
    thread.start()
    try:
        yield sampler.result
    finally:
        sampler._stop.set()
        thread.join()


def run_clients(app: WorkbenchApp, mode: str, timeout_s: float, **options: object) -> dict:
    """One `load_clients` run against the app; its JSON report."""
    command = [sys.executable, "-m", "workbench.benches.load_clients", mode, "--url", app.url]
    for name, value in options.items():
        if value is not None:
            flag = "--" + name.replace("_", "-")
            command += [flag, *map(str, value)] if isinstance(value, tuple) else [flag, str(value)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s + CLIENT_TIMEOUT_MARGIN_S)
    if done.returncode != 0:
        raise RuntimeError(f"load clients ({mode}) failed:\n{done.stderr[-4000:]}")
    return json.loads(done.stdout.splitlines()[-1])


def start_app(
    preset: Path, folder: Path, adaptive_samples: bool | None = False, budget: ConnectionBudget | None = None
) -> WorkbenchApp:
    """The page as `serve` starts it, on a free loopback port, with its own folders."""
    (folder / "presets").mkdir(exist_ok=True)
    app = WorkbenchApp(
        load_preset(preset),
        port=0,
        presets_dir=folder / "presets",
        runs_dir=folder / "runs",
        adaptive_samples=adaptive_samples,
        connection_budget=budget,
    )
    app.start()
    return app


def first_slider(app: WorkbenchApp) -> tuple[str, tuple[float, float]]:
    """A cost-weight slider's uuid and two values in its range: what a flood moves."""
    widget = next(iter(app.weight_widgets.values()))
    value = float(widget.value)
    return widget._impl.uuid, (value, value * 0.9 if value else 0.1)


def _clients_summary(report: dict) -> dict:
    clients = report["clients"]
    return {
        "clients": len(clients),
        "clients_with_scene_updates": sum(1 for seen in clients if seen["scene_frames"] > 0),
        "clients_closed_early": sum(1 for seen in clients if seen["closed_early"]),
        "worst_client_gap_s": round(max((seen["worst_gap_s"] for seen in clients), default=0.0), 3),
        "frames_min": min((seen["frames"] for seen in clients), default=0),
    }


def _phase(sample: Sampled) -> dict:
    return {
        "replans_per_s": round(sample.replans_per_s, 2),
        "worst_replan_gap_s": round(sample.worst_replan_gap_s, 3),
        "resident_mb_start": round(sample.resident_mb_start, 1),
        "resident_mb_end": round(sample.resident_mb_end, 1),
        "resident_mb_peak": round(sample.resident_mb_peak, 1),
        "threads_peak": sample.threads_peak,
    }


def hold_phase(app: WorkbenchApp, clients: int, seconds: float, flood_per_s: float = 0.0) -> dict:
    slider, values = first_slider(app)
    with sampled(app) as sample:
        report = run_clients(
            app,
            "hold",
            seconds,
            clients=clients,
            seconds=seconds,
            slider=slider if flood_per_s else None,
            values=values if flood_per_s else None,
            flood_per_s=flood_per_s or None,
        )
    row = {**_clients_summary(report), **_phase(sample)}
    if flood_per_s:
        row.update(flood_sent=report["flood_sent"], dropped_mid_frame=report["dropped_mid_frame"])
    return row


def churn_phase(app: WorkbenchApp, cycles: int, burst: int, seconds: float) -> dict:
    with sampled(app) as sample:
        report = run_clients(app, "churn", seconds, cycles=cycles, burst=burst)
    return {**report, **_phase(sample), "seconds": round(report["seconds"], 1)}


def bench_serve_load(
    presets: list[Path], clients: int, cycles: int, flood_per_s: float, seconds: float, out: str | None
) -> list[dict]:
    rows = []
    for preset in presets:
        row = {"date": datetime.now(UTC).strftime("%Y-%m-%d")}
        with tempfile.TemporaryDirectory(prefix="serve-load-") as folder:
            app = start_app(preset, Path(folder))
            try:
                row.update(served_phases(app, clients, cycles, flood_per_s, seconds))
            finally:
                app.stop()
        with tempfile.TemporaryDirectory(prefix="serve-load-") as folder:
            app = start_app(preset, Path(folder), budget=ConnectionBudget(handshakes_per_s=UNMETERED_PER_S))
            try:
                row["churn_unmetered"] = unmetered_churn(app, clients, cycles, seconds)
            finally:
                app.stop()
        rows.append(row)
        print(json.dumps(row))
        append_row(out, row)
    return rows


def served_phases(app: WorkbenchApp, clients: int, cycles: int, flood_per_s: float, seconds: float) -> dict:
    """With the page's connection budget: 1 tab, N tabs, a burst of connections, N tabs
    again, N tabs beside a slider flood and dropped connections."""
    hold_phase(app, 1, min(seconds, 5.0))  # warm-up: first plans, caches, the page's state built
    started_mb, started_threads = resident_mb(), threading.active_count()
    phases = {
        "one_client": hold_phase(app, 1, seconds),
        "many_clients": hold_phase(app, clients, seconds),
        "burst": churn_phase(app, cycles, clients, seconds),
        "many_clients_after_burst": hold_phase(app, clients, seconds),
        "flood": hold_phase(app, clients, seconds, flood_per_s),
    }
    return {
        "preset": app.preset.name,
        "samples_per_tile": app.live.smpc.config.samples_per_tile,
        "resident_mb_start": round(started_mb, 1),
        "resident_mb_end": round(resident_mb(), 1),
        "threads_start": started_threads,
        "threads_end": threading.active_count(),
        **phases,
        "refused": app.access.budget.refused,
        "heap_trims": app.heap.trims,
    }


def unmetered_churn(app: WorkbenchApp, clients: int, cycles: int, seconds: float) -> dict:
    """C handshakes that all go through (no handshake rate), in CHURN_ROUNDS rounds with
    the planner paused (its own allocations apart): the memory left behind after each
    round once the page has cleaned up (or QUIET_WAIT_S has passed). The first round
    sets the allocator's high-water mark; a leak shows as growth over the later ones."""
    hold_phase(app, 1, min(seconds, 5.0))  # warm-up, as above
    app.live.pause(True)
    memory, in_use, objects = [resident_mb()], [heap_in_use_mb()], [len(gc.get_objects())]
    trims, churned = app.heap.trims, []
    for round_cycles in _split(cycles, CHURN_ROUNDS):
        churned.append(churn_phase(app, round_cycles, clients, seconds))
        done = app.heap.trims  # the clean-up after the round comes a quiet QUIET_S later
        deadline = time.monotonic() + QUIET_WAIT_S
        while app.heap.trims == done and time.monotonic() < deadline:
            time.sleep(0.05)
        memory.append(resident_mb())
        in_use.append(heap_in_use_mb())
        objects.append(len(gc.get_objects()))
    app.live.pause(False)
    return {
        "opened": sum(round_["opened"] for round_ in churned),
        "refused": sum(round_["refused"] for round_ in churned),
        "seconds": round(sum(round_["seconds"] for round_ in churned), 1),
        "resident_mb_after_rounds": [round(value, 1) for value in memory],
        "heap_in_use_mb_after_rounds": [None if value is None else round(value, 1) for value in in_use],
        "objects_after_rounds": objects,
        "heap_trims": app.heap.trims - trims,
    }


def _split(total: int, parts: int) -> list[int]:
    return [total // parts + (index < total % parts) for index in range(parts)]


class _Errors(logging.Handler):
    """Counts records at warning level or above, keeping the first few."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(f"{record.levelname} {record.name}: {record.getMessage()}")


class _Tee(io.TextIOBase):
    """stderr as it was, plus a copy: viser prints callback errors there as tracebacks."""

    def __init__(self, stream: io.TextIOBase) -> None:
        self.stream, self.copy = stream, io.StringIO()

    def write(self, text: str) -> int:
        self.copy.write(text)
        return self.stream.write(text)

    def flush(self) -> None:
        self.stream.flush()


def bench_serve_soak(preset: Path, seconds: float, out: str | None) -> dict:
    errors, tee = _Errors(), _Tee(sys.stderr)
    logging.getLogger().addHandler(errors)
    logging.captureWarnings(True)  # a Python warning (viser warns of writes to closed tabs) counts too
    with tempfile.TemporaryDirectory(prefix="serve-soak-") as folder, contextlib.redirect_stderr(tee):
        app = start_app(preset, Path(folder), adaptive_samples=None)  # exactly as `serve` plans
        try:
            hold_phase(app, 1, min(seconds, 5.0))  # warm-up, as serve-load
            slider, values = first_slider(app)
            threads_start = threading.active_count()
            with sampled(app) as sample:
                report = run_clients(app, "soak", seconds, seconds=seconds, slider=slider, values=values)
            threads_end = threading.active_count()
        finally:
            app.stop()
            logging.captureWarnings(False)
            logging.getLogger().removeHandler(errors)
    tracebacks = tee.copy.getvalue().count("Traceback")
    row = {
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
        "preset": app.preset.name,
        "seconds": round(sample.seconds, 1),
        "slider_moves": report["slider_moves"],
        **_clients_summary(report),
        **_phase(sample),
        "threads_start": threads_start,
        "threads_end": threads_end,
        "second_half_growth": second_half_growth(sample.memory_trace),
        "memory_trace": sample.memory_trace,
        "errors_logged": len(errors.records) + tracebacks,
        "first_errors": errors.records[:3],
    }
    print(json.dumps(row))
    append_row(out, row)
    return row
