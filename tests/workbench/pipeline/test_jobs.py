"""Background jobs: real `smpc2rl` processes in their own session, found again from disk,
and the page's starters that launch them (a viser server without a tab)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path

import pytest
import viser

from tasks.progress import PROGRESS_FILE, Progress, write_progress
from tests.workbench.tabs import free_port
from workbench.pipeline.jobs import Job, JobManager
from workbench.ui.jobs_panel import JobsPanel

PRESET = Path(__file__).resolve().parents[3] / "presets" / "toy_push_cpu.json"


@pytest.fixture
def server() -> Iterator[viser.ViserServer]:
    """A page's server without a tab, for the panels' starters."""
    page = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield page
    page.stop()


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
    args = ["collect", "--preset", str(PRESET), "--dataset-samples", "100000", "--tiles", "4"]
    args += ["--out", str(folder / "d")]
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


def test_the_ablation_starter_launches_smpc2rl_ablate_on_the_frozen_preset(
    tmp_path: Path, server: viser.ViserServer
) -> None:
    manager = JobManager(tmp_path)
    panel = JobsPanel(server.gui, manager, "mujoco", "toy_push", freeze_preset=lambda: PRESET)
    panel.figure.value, panel.seeds.value, panel.budget.value = "phase-out", 3, "cpu"
    job = panel.ablate()
    assert job is not None
    manager.cancel(job)  # the command line is the point, not the grid
    (listed,) = JobManager(tmp_path).jobs()
    folder = tmp_path / job.id
    assert listed.kind == "ablate" and listed.output == str(folder / "ablation")
    assert listed.args == [
        "ablate", "phase-out", "--preset", str(PRESET), "--seeds", "3", "--budget", "cpu",
        "--backend", "mujoco", "--out", str(folder / "ablation"),
    ]  # fmt: skip
    panel.figure.value = "all"  # every figure in one pool, its progress file counting all cells
    every = panel.ablate()
    assert every is not None
    manager.cancel(every)
    assert every.args[:2] == ["ablate", "all"] and every.output == str(tmp_path / every.id / "ablation")
    panel.figure.value = "../../evil"  # a value the dropdown does not offer
    assert panel.ablate() is None and "Not started" in panel.message.content
    assert len(manager.jobs()) == 2


def test_the_collect_starter_passes_the_chosen_contact_filter_and_refuses_one_not_offered(
    tmp_path: Path, server: viser.ViserServer
) -> None:
    manager = JobManager(tmp_path)
    panel = JobsPanel(server.gui, manager, "mujoco", "toy_push", freeze_preset=lambda: PRESET)
    plain = panel.collect()
    assert plain is not None
    manager.cancel(plain)
    assert "--contact-mode" not in plain.args  # the preset's own filter
    panel.keep_mode.value, panel.min_share.value = "arm", 0.9
    filtered = panel.collect()
    assert filtered is not None
    manager.cancel(filtered)
    assert filtered.args[-4:] == ["--contact-mode", "arm", "--min-mode-share", "0.9"]
    panel.keep_mode.value = "none"  # a value the dropdown does not offer
    assert panel.collect() is None and "Not started" in panel.message.content
    assert "modes" in panel.message.content
    assert len(manager.jobs()) == 2


def test_a_contact_filter_is_refused_in_the_panel_for_a_task_without_an_object(
    tmp_path: Path, server: viser.ViserServer
) -> None:
    manager = JobManager(tmp_path)
    panel = JobsPanel(server.gui, manager, "mujoco", "spot_reach", freeze_preset=lambda: PRESET)
    panel.keep_mode.value = "arm"
    assert panel.collect() is None and "no object" in panel.message.content
    assert manager.jobs() == []


def test_an_ablation_reads_cells_done_of_the_total_its_progress_file_gives(tmp_path: Path) -> None:
    manager = JobManager(tmp_path)
    folder = manager.next_folder("ablate", "toy")
    job = Job(id=folder.name, kind="ablate", args=["ablate"], output=str(folder / "ablation"), total=0, started=0.0)
    (folder / "job.json").write_text(json.dumps(asdict(job)))
    progress = manager.progress(job)
    assert (progress.done, progress.total, progress.fraction, progress.stage) == (0, 0, 0.0, None)
    (folder / "ablation").mkdir()
    write_progress(folder / "ablation" / PROGRESS_FILE, Progress(3, 8, "cells", stage="K = 64, seed 1"))
    progress = manager.progress(job)
    assert (progress.done, progress.total, progress.stage) == (3, 8, "K = 64, seed 1")
    assert progress.fraction == 3 / 8
    (folder / "exit.json").write_text(json.dumps({"code": 0}))
    progress = manager.progress(job)
    assert (progress.state, progress.done, progress.total, progress.fraction) == ("done", 8, 8, 1.0)


def _finished_train_job(manager: JobManager, label: str, code: int) -> Job:
    folder = manager.next_folder("train", label)
    job = Job(id=folder.name, kind="train", args=["train"], output=str(folder / "run"), total=20, started=0.0)
    (folder / "job.json").write_text(json.dumps(asdict(job)))
    (folder / "exit.json").write_text(json.dumps({"code": code}))
    return job


def test_a_finished_train_job_offers_its_best_policy_to_the_compare_panel(
    tmp_path: Path, server: viser.ViserServer
) -> None:
    manager = JobManager(tmp_path)
    panel = JobsPanel(server.gui, manager, "mujoco", "toy_push", freeze_preset=lambda: PRESET, compare=lambda _: None)
    failed = _finished_train_job(manager, "failed", 1)  # ended before its first checkpoint
    done = _finished_train_job(manager, "done", 0)
    run = Path(done.output)
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"")
    panel.refresh(force=True)
    assert panel.panels[failed.id].compare_button.disabled
    finished = panel.panels[done.id]
    assert not finished.compare_button.disabled and finished.policy() == run / "checkpoint.pt"
    (run / "best.pt").write_bytes(b"")
    assert finished.policy() == run / "best.pt"  # the best evaluated policy, where there is one


def test_a_job_read_before_its_process_started_is_starting_and_its_panel_waits_for_the_end(
    tmp_path: Path, server: viser.ViserServer
) -> None:
    """`launch` records the job before its process exists (pid 0): a panel made from that
    record must not take the job for ended, or a finished train job's Compare button would
    stay disabled for good."""
    from workbench.pipeline.jobs import JobProgress
    from workbench.ui.jobs_panel import JobPanel

    manager = JobManager(tmp_path)
    folder = manager.next_folder("train", "toy")
    early = Job(id=folder.name, kind="train", args=[], output=str(folder / "run"), total=20, started=time.time())
    assert manager.progress(early).state == "starting"
    panel = JobPanel(server.gui, manager, early, compare=lambda _: None)
    panel.update(JobProgress(**{**asdict(manager.progress(early)), "state": "lost"}))
    assert not panel.finished and panel.compare_button.disabled
    (folder / "run").mkdir(parents=True)
    (folder / "run" / "checkpoint.pt").write_bytes(b"")
    panel.update(JobProgress(**{**asdict(manager.progress(early)), "state": "done"}))
    assert panel.finished and not panel.compare_button.disabled
