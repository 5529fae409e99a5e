"""Collection spread over processes: disjoint seeds and episode ids, one dataset.

Worker i collects into `DIR/workers/<i>/`, a complete dataset of its own (so each resumes
on its own), with seed `seed + i * WORKER_SEED_STRIDE`, episode ids from
`i * WORKER_EPISODE_STRIDE` and its share of the samples. When all have finished,
`DIR/manifest.json` lists every worker's shards (paths relative to DIR) with their
checksums and the merged teacher statistics, so DIR reads like any dataset. Rerunning
the command resumes the workers and merges again. Each worker holds its own folder's
lock (`tasks.locks`), the merger DIR's.

Two launchers: `collect --workers N` starts the workers as processes on this host
(`collection.worker`, each handed its settings whole; given devices, each sees only its
GPU), and `torchrun ... -m workbench.cli collect` makes every rank a worker, on as many
nodes as the rendezvous joins (DIR on a folder they share); rank 0 merges once all ranks
are done.
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import replace
from datetime import timedelta
from pathlib import Path

import torch
import torch.distributed as dist

from rl.dataset import DatasetError, Manifest, ShardRecord, Statistics, load_manifest, save_manifest
from rl.provenance import PHYSICS
from tasks.locks import folder_lock
from workbench.collection import worker
from workbench.collection.collect import CollectSettings, collect
from workbench.collection.worker import WorkerJob
from workbench.planning.seeds import WORKER_SEED_STRIDE
from workbench.presets import Preset

WORKER_EPISODE_STRIDE = 1_000_000_000
# A rank that finishes early waits at the barrier for the slowest: collection can take days.
RANK_BARRIER_TIMEOUT = timedelta(days=7)


def gpu_devices(spec: str, available: int) -> list[str]:
    """`--gpus all` or `--gpus N`: the CUDA devices, one worker each."""
    if available < 1:
        raise ValueError(f"--gpus {spec}: no CUDA device is visible on this machine")
    if spec == "all":
        return [f"cuda:{i}" for i in range(available)]
    try:
        count = int(spec)
    except ValueError:
        raise ValueError(f"--gpus {spec!r} must be 'all' or a count in [1, {available}]") from None
    if not 1 <= count <= available:
        raise ValueError(f"--gpus {count} must lie in [1, {available}] (the visible CUDA devices)")
    return [f"cuda:{i}" for i in range(count)]


def collect_parallel(
    preset: Preset, settings: CollectSettings, out: Path, workers: int, devices: list[str] | None = None
) -> Manifest:
    if workers < 2:
        raise ValueError(f"workers={workers} must be >= 2 (one worker: plain collect)")
    if devices is not None and len(devices) != workers:
        raise ValueError(f"devices lists {len(devices)} entries for {workers} workers; give one per worker")
    with folder_lock(out):
        return _collect_parallel(preset, settings, out, workers, devices)


def worker_folder(out: Path, index: int) -> Path:
    return out / "workers" / f"{index:02d}"


def worker_settings(settings: CollectSettings, index: int, workers: int) -> CollectSettings:
    """Worker `index`'s share of the samples, its own seed and its own episode ids."""
    share = settings.samples // workers + (1 if index < settings.samples % workers else 0)
    return replace(
        settings,
        samples=share,
        seed=settings.seed + index * WORKER_SEED_STRIDE,
        first_episode_id=index * WORKER_EPISODE_STRIDE,
    )


def _collect_parallel(
    preset: Preset, settings: CollectSettings, out: Path, workers: int, devices: list[str] | None
) -> Manifest:
    parts = [worker_folder(out, i) for i in range(workers)]
    running = []
    for index, part in enumerate(parts):
        job = WorkerJob(preset, worker_settings(settings, index, workers), part)
        environment = dict(os.environ)
        if devices is not None:
            environment["CUDA_VISIBLE_DEVICES"] = devices[index].removeprefix("cuda:")
        part.mkdir(parents=True, exist_ok=True)
        log = open(part / "worker.log", "a")  # noqa: SIM115 - closed after the worker exits
        streams = {"stdin": subprocess.PIPE, "stdout": log, "stderr": subprocess.STDOUT}
        process = subprocess.Popen(worker.command(), env=environment, **streams)
        process.stdin.write(worker.encode(job))
        process.stdin.close()
        running.append((index, process, log))
    failed = []
    for index, process, log in running:
        if process.wait() != 0:
            failed.append(index)
        log.close()
    if failed:
        names = ", ".join(str(parts[i] / "worker.log") for i in failed)
        raise DatasetError(f"collection workers {failed} failed; see {names}; rerun the command to resume")
    return merge_workers(out, parts)


def collect_as_torchrun_rank(preset: Preset, settings: CollectSettings, out: Path) -> Manifest | None:
    """This process's part of a collection launched by torchrun (RANK, WORLD_SIZE and the
    rendezvous in the environment): collect into its worker folder, wait for every rank,
    and on rank 0 merge the manifest (None on the other ranks). On a GPU each rank plans on
    `cuda:<LOCAL_RANK>`; gloo carries only the barrier, so the ranks need no GPU link."""
    rank, workers = int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
    if settings.sim.backend == "warp" and torch.cuda.is_available():
        rank_device = f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
        settings = replace(settings, sim=replace(settings.sim, device=rank_device))
    dist.init_process_group("gloo", timeout=RANK_BARRIER_TIMEOUT)
    try:
        failed = torch.zeros(1)
        try:
            collect(preset, worker_settings(settings, rank, workers), worker_folder(out, rank))
        except Exception:
            failed += 1  # told to every rank below, so none waits on a barrier the failed one never reaches
            dist.all_reduce(failed)
            raise
        dist.all_reduce(failed)  # the barrier: every rank's outcome
        if failed.item():
            raise DatasetError(f"{int(failed.item())} collection rank(s) failed; see their logs; rerun to resume")
        if rank != 0:
            return None
        with folder_lock(out):
            return merge_workers(out, [worker_folder(out, i) for i in range(workers)])
    finally:
        dist.destroy_process_group()


def merge_workers(out: Path, parts: list[Path]) -> Manifest:
    """Write DIR/manifest.json over the workers' datasets (atomic; the workers' stay)."""
    manifests = [load_manifest(part) for part in parts]
    first = manifests[0]
    for part, manifest in zip(parts, manifests, strict=True):
        same = (manifest.preset_hash, manifest.fields, manifest.contact_filter, manifest.policy_starts)
        if same != (first.preset_hash, first.fields, first.contact_filter, first.policy_starts):
            raise DatasetError(
                f"{part} was collected with another preset, schema, filter or policy starts than {parts[0]}"
            )
        physics = {name: manifest.libraries.get(name) for name in PHYSICS}
        if physics != {name: first.libraries.get(name) for name in PHYSICS}:
            raise DatasetError(
                f"{part} was collected on {physics}, {parts[0]} on other physics: one dataset is one simulator; "
                "install the same versions on every node"
            )
    shards = [
        ShardRecord(**{**record.model_dump(), "file": str(part.relative_to(out) / record.file)})
        for part, manifest in zip(parts, manifests, strict=True)
        for record in manifest.shards
    ]
    statistics = Statistics(
        finished_episodes=sum(m.statistics.finished_episodes for m in manifests),
        successful_episodes=sum(m.statistics.successful_episodes for m in manifests),
        invalid_episodes=sum(m.statistics.invalid_episodes for m in manifests),
        dropped_by_contact_filter=sum(m.statistics.dropped_by_contact_filter for m in manifests),
        completion_times_s=[t for m in manifests for t in m.statistics.completion_times_s],
        contact_mode_counts={
            mode: sum(m.statistics.contact_mode_counts.get(mode, 0) for m in manifests)
            for mode in sorted({mode for m in manifests for mode in m.statistics.contact_mode_counts})
        },
    )
    merged = Manifest(
        **{
            **first.model_dump(),
            "shards": [s.model_dump() for s in shards],
            "statistics": statistics.model_dump(),
            "next_episode_id": max(m.next_episode_id for m in manifests),
        }
    )
    save_manifest(out, merged)
    return merged
