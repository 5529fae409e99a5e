"""`smpc2rl bench sim`: physics steps per second of each backend, scene and world count.

Both backends run in the same invocation, so every GPU row has its CPU baseline from
the same machine and moment. Controls are held at the scene's home targets; the
number reported is worlds x substeps / wall time of the stepping calls alone.
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path

import torch

from tasks.records import append_record
from tasks.scenes import build_scene, home_controls
from tasks.sim import Backend, make_simulator


@dataclass(frozen=True)
class SimBenchRow:
    backend: str
    device: str
    scene: str
    nworld: int
    nsubsteps: int
    calls: int
    seconds: float
    steps_per_second: float


def device_name(backend: Backend, device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    cores = os.cpu_count()
    return f"{platform.processor() or platform.machine()} ({cores} cores)"


def append_row(out: str | None, row: dict) -> None:
    """Append one result as a JSON line (the benchmarks' shared output format)."""
    if out:
        append_record(Path(out), row)


def bench_one(
    scene: str, backend: Backend, nworld: int, calls: int, nsubsteps: int, nthread: int | None = None
) -> SimBenchRow:
    model = build_scene(scene)
    sim = make_simulator(model, backend, nworld, nthread=nthread)
    sim.ctrl[:] = torch.as_tensor(home_controls(model), dtype=sim.dtype, device=sim.device)
    sim.step(nsubsteps)  # compile / capture outside the timed loop
    sim.synchronize()
    start = time.perf_counter()
    for _ in range(calls):
        sim.step(nsubsteps)
    sim.synchronize()
    seconds = time.perf_counter() - start
    sim.check_overflow()
    return SimBenchRow(
        backend=backend,
        device=device_name(backend, sim.device),
        scene=scene,
        nworld=nworld,
        nsubsteps=nsubsteps,
        calls=calls,
        seconds=round(seconds, 4),
        steps_per_second=round(nworld * nsubsteps * calls / seconds, 1),
    )


def run(
    scenes: list[str],
    backends: list[Backend],
    worlds: list[int],
    calls: int,
    nsubsteps: int,
    out: str | None,
) -> list[SimBenchRow]:
    rows = []
    stamp = datetime.now(UTC).strftime("%Y-%m-%d")
    print(f"# smpc2rl bench sim, {stamp}")
    print("| backend | device | scene | worlds | steps/s |")
    print("|---|---|---|---|---|")
    for backend in backends:
        for scene in scenes:
            for nworld in worlds:
                row = bench_one(scene, backend, nworld, calls, nsubsteps)
                rows.append(row)
                cells = (row.backend, row.device, row.scene, row.nworld, f"{row.steps_per_second:,.0f}")
                print("| " + " | ".join(map(str, cells)) + " |")
                append_row(out, {"date": stamp, **asdict(row)})
    return rows
