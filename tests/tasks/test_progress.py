"""`progress.json`: one form written and read back, an older collection's form still read."""

from __future__ import annotations

import json
from pathlib import Path

from tasks.progress import PROGRESS_FILE, Progress, read_progress, write_progress


def test_a_report_reads_back_as_written_and_absence_or_garbage_is_none(tmp_path: Path) -> None:
    path = tmp_path / PROGRESS_FILE
    assert read_progress(path) is None
    report = Progress(40, 100, "samples", rate_per_s=2.5, eta_s=24.0, success_rate=0.9, stage="3 episodes")
    write_progress(path, report)
    assert read_progress(path) == report
    path.write_text("[1, 2]")
    assert read_progress(path) is None


def test_a_collections_report_of_the_older_form_is_read(tmp_path: Path) -> None:
    path = tmp_path / PROGRESS_FILE
    older = {"samples": 40, "target": 100, "samples_per_s": 2.5, "eta_s": 24.0, "episodes": 3, "success_rate": 0.9}
    path.write_text(json.dumps(older))
    assert read_progress(path) == Progress(40, 100, "samples", rate_per_s=2.5, eta_s=24.0, success_rate=0.9)
