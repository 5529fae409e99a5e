"""`progress.json`: how far a background job has come, in one form for every job that writes one.

A collection counts samples and an ablation grid counts cells; both rewrite the file
atomically as they go, and the page's job panel reads it the same way for either, to
show done of total, the rate, the time left, the success so far and what runs now.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from tasks.files import read_document, write_atomic

PROGRESS_FILE = "progress.json"


@dataclass(frozen=True)
class Progress:
    done: int
    total: int
    unit: str  # what done and total count: samples, cells
    rate_per_s: float | None = None  # units per second
    eta_s: float | None = None
    success_rate: float | None = None  # the teacher's so far (a collection)
    stage: str | None = None  # what runs now, in words


def write_progress(path: Path, progress: Progress) -> None:
    write_atomic(path, json.dumps(asdict(progress)))


def read_progress(path: Path) -> Progress | None:
    """The job's last report; None where there is none yet or it is not one (a reader polls
    while the job starts, so absence is normal)."""
    try:
        report = json.loads(read_document(path))
        if "samples" in report and "done" not in report:  # a collection's report before this form
            report = {"done": report["samples"], "total": report.get("target", 0), "unit": "samples",
                      "rate_per_s": report.get("samples_per_s"), "eta_s": report.get("eta_s"),
                      "success_rate": report.get("success_rate")}  # fmt: skip
        known = {field.name for field in fields(Progress)}
        return Progress(**{name: value for name, value in report.items() if name in known})
    except (FileNotFoundError, ValueError, TypeError, AttributeError):
        return None
