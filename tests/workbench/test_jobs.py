"""Background jobs: real `smpc2rl` processes in their own session, found again from disk."""

from __future__ import annotations

import time
from pathlib import Path

from workbench.pipeline.jobs import JobManager

PRESET = Path(__file__).resolve().parents[2] / "presets" / "toy_push_cpu.json"


def _wait_for(manager: JobManager, job, states: set[str], timeout: float = 120.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        progress = manager.progress(job)
        if progress.state in states:
            return progress
        time.sleep(0.2)
    raise AssertionError(f"job {job.id} did not reach {states}; last: {manager.progress(job)}")


def test_a_failing_job_reports_failed_with_its_log(tmp_path: Path) -> None:
    manager = JobManager(tmp_path)
    folder = manager.next_folder("export", "missing")
    job = manager.launch("export", folder, ["export", str(tmp_path / "nothing"), "--to", "npz"], folder / "x.npz", 1)
    progress = _wait_for(manager, job, {"done", "failed"})
    assert progress.state == "failed"
    assert "nothing" in progress.log_tail


def test_a_collect_job_advances_can_be_cancelled_and_is_listed_after_a_restart(tmp_path: Path) -> None:
    manager = JobManager(tmp_path)
    folder = manager.next_folder("collect", "toy")
    args = ["collect", "--preset", str(PRESET), "--samples", "100000", "--tiles", "4", "--out", str(folder / "d")]
    job = manager.launch("collect", folder, args, folder / "d", 100_000)
    deadline = time.monotonic() + 120
    while manager.progress(job).done == 0:
        assert time.monotonic() < deadline, manager.progress(job).log_tail
        assert manager.progress(job).state == "running", manager.progress(job).log_tail
        time.sleep(0.2)
    assert 0 < manager.progress(job).fraction < 1
    again = JobManager(tmp_path)  # a restarted server
    assert [j.id for j in again.jobs()] == [job.id]
    again.cancel(again.jobs()[0])
    assert _wait_for(again, job, {"cancelled"}).state == "cancelled"
    time.sleep(1.0)
    assert not JobManager._alive(job)
