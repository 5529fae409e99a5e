"""One worker of a parallel collection, run as a process of its own.

`parallel` starts `python -m workbench.collection.worker` and writes the worker's whole
job to its stdin, pickled: the preset and the `CollectSettings` its parent holds, with
the worker's share, seed and episode ids already in them. So a worker collects exactly
what its parent was asked for, and no command line has to be kept in step with every
collect setting (rollout options, contact filter, policy starts, ...). The pickle passes
between two processes of the same program on one host and is never written to disk.
"""

from __future__ import annotations

import pickle
import sys
from dataclasses import dataclass
from pathlib import Path

from workbench.collection.collect import CollectSettings, collect
from workbench.presets import Preset


@dataclass(frozen=True)
class WorkerJob:
    """What one worker collects, and where."""

    preset: Preset
    settings: CollectSettings
    out: Path


def command() -> list[str]:
    """The worker process's command line: this module, run by this interpreter."""
    return [sys.executable, "-m", "workbench.collection.worker"]


def encode(job: WorkerJob) -> bytes:
    return pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)


def decode(data: bytes) -> WorkerJob:
    job = pickle.loads(data)  # the parent's own bytes (module docstring)
    if not isinstance(job, WorkerJob):
        raise TypeError(f"a collection worker reads a WorkerJob on stdin, not {type(job).__name__}")
    return job


def main() -> int:
    job = decode(sys.stdin.buffer.read())
    manifest = collect(job.preset, job.settings, job.out)
    print(f"{job.out}: {manifest.samples} samples in {len(manifest.shards)} shards")
    return 0


if __name__ == "__main__":
    # Run as `-m`, this file is `__main__`; the job was pickled against the importable
    # module's `WorkerJob`, so the work is done there.
    from workbench.collection.worker import main as importable_main

    sys.exit(importable_main())
