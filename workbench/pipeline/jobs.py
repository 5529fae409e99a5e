"""Background jobs (collect, train, export, tune, ablate) that outlive the page and the server.

A job is a folder `runs/<id>/` holding `job.json` (what was asked), `log.txt` (the
command's output) and, once it ends, `exit.json` (its exit code). The server starts a
small runner process in its own session (`python -m workbench.pipeline.jobs <folder>`), which runs
the `smpc2rl` subcommand and records how it ended; so a job keeps running when the server
stops, and a restarted server finds it again by scanning `runs/`. Progress is read from
what the subcommand writes anyway: a dataset's `progress.json`, a run's `metrics.jsonl`,
a search's `trials.jsonl`, an ablation's `progress.json` (cells of its grid finished).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from tasks.files import read_document, write_atomic
from tasks.progress import PROGRESS_FILE, read_progress
from tasks.records import DamagedRecords, read_records

KINDS = ("collect", "train", "export", "tune", "ablate")
LOG_TAIL_CHARS = 2000


@dataclass(frozen=True)
class Job:
    id: str
    kind: str
    args: list[str]  # the smpc2rl subcommand and its flags
    output: str  # the folder or file the subcommand writes (its progress is read there)
    # samples (collect), env steps (train) or trials (tune) asked for; 1 for export; 0 for an
    # ablation, whose grid the runner sizes (its progress.json says how many cells)
    total: int
    started: float
    pid: int = 0


@dataclass(frozen=True)
class JobProgress:
    state: str  # starting, running, done, failed, cancelled, lost
    done: int
    total: int
    rate: float  # units per second
    eta_s: float | None
    success_rate: float | None
    curve: list[tuple[float, float]]  # (units done, success rate)
    log_tail: str
    stage: str | None = None  # what the job is doing now, where it says (a collection's episodes, a grid's cell)

    @property
    def fraction(self) -> float:
        return min(1.0, self.done / self.total) if self.total else 0.0


class JobManager:
    def __init__(self, runs: Path) -> None:
        self.runs = runs

    def next_folder(self, kind: str, label: str) -> Path:
        """A fresh `runs/<kind>-<label>-<time>` folder (created), for the job's outputs."""
        if kind not in KINDS:
            raise ValueError(f"job kind {kind!r} must be one of {', '.join(KINDS)}")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        folder, suffix = self.runs / f"{kind}-{label}-{stamp}", 1
        while folder.exists():
            suffix += 1
            folder = self.runs / f"{kind}-{label}-{stamp}-{suffix}"
        folder.mkdir(parents=True)
        return folder

    def launch(self, kind: str, folder: Path, args: list[str], output: Path, total: int) -> Job:
        """Start `smpc2rl <args>` for a folder from `next_folder`; `output` is where it writes."""
        job = Job(id=folder.name, kind=kind, args=args, output=str(output), total=total, started=time.time())
        write_atomic(folder / "job.json", json.dumps(asdict(job), indent=1))
        with open(folder / "log.txt", "wb") as log:
            runner = subprocess.Popen(
                [sys.executable, "-m", "workbench.pipeline.jobs", str(folder)],
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,  # its own process group: survives the server, cancels as one
            )
        job = Job(**{**asdict(job), "pid": runner.pid})
        write_atomic(folder / "job.json", json.dumps(asdict(job), indent=1))
        return job

    def jobs(self) -> list[Job]:
        """Every job under `runs/`, oldest first."""
        found = []
        for path in sorted(self.runs.glob("*/job.json")):
            try:
                found.append(Job(**json.loads(read_document(path))))
            except (ValueError, TypeError):
                continue  # a folder that is not a job
        return sorted(found, key=lambda job: job.started)

    def cancel(self, job: Job) -> None:
        if self._alive(job):
            os.killpg(job.pid, signal.SIGTERM)
        exit_path = self.runs / job.id / "exit.json"
        if not exit_path.exists():
            write_atomic(exit_path, json.dumps({"code": None, "cancelled": True}))

    def progress(self, job: Job) -> JobProgress:
        folder = self.runs / job.id
        ending = _read_json(folder / "exit.json")
        if ending is None:
            # pid 0: its job.json was read before the process was started and recorded
            state = "starting" if job.pid <= 0 else "running" if self._alive(job) else "lost"
        elif ending.get("cancelled"):
            state = "cancelled"
        else:
            state = "done" if ending.get("code") == 0 else "failed"
        done, total, rate, eta, success, curve, stage = 0, job.total, 0.0, None, None, [], None
        output = Path(job.output)
        if job.kind in ("collect", "ablate"):  # each counts in its own unit: samples, cells of a grid
            report = read_progress(output / PROGRESS_FILE)
            if report is not None:
                done, rate, eta = report.done, report.rate_per_s or 0.0, report.eta_s
                success, stage = report.success_rate, report.stage
                total = report.total if job.kind == "ablate" else total
        elif job.kind == "train":
            records = job_records(output / "metrics.jsonl")
            if records:
                last = records[-1]
                done, success = last["env_steps"], last["success_rate"]
                # env_steps_per_s counts transitions (all parallel envs); progress counts env steps
                rate = last["env_steps_per_s"] * last["env_steps"] / max(1, last["transitions"])
                eta = (job.total - done) / rate if rate else None
                curve = [(r["env_steps"], r["success_rate"]) for r in records]
        elif job.kind == "tune":  # a weight search: trials done, and the best success so far
            records = job_records(output / "trials.jsonl")
            done = len(records)
            if records:
                success = max(r["scores"]["success_rate"] for r in records)
                spent = sum(r["wall_s"] for r in records)
                rate = done / spent if spent else 0.0
                eta = (job.total - done) / rate if rate else None
        if state == "done":
            done = max(done, total)
        log = _tail(folder / "log.txt")
        return JobProgress(state, int(done), int(total), float(rate), eta, success, curve, log, stage)

    @staticmethod
    def _alive(job: Job) -> bool:
        if job.pid <= 0:
            return False
        try:
            os.kill(job.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        # A finished child of this process stays a zombie until reaped; it is not running.
        try:
            reaped, _ = os.waitpid(job.pid, os.WNOHANG)
        except ChildProcessError:
            return True  # not our child (started by an earlier server): alive
        return reaped == 0


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(read_document(path))
    except (FileNotFoundError, ValueError):
        return None


def job_records(path: Path) -> list[dict]:
    """A job's records file as far as it is whole (`tasks.records`): a damaged file shows
    as no progress in the panel rather than breaking the panel's refresh."""
    try:
        return read_records(path)
    except DamagedRecords:
        return []


def _tail(path: Path) -> str:
    """The log's end as a terminal shows it: progress lines redrawn with \\r collapse."""
    try:
        with open(path, "rb") as stream:
            stream.seek(max(0, path.stat().st_size - 4 * LOG_TAIL_CHARS))
            text = stream.read().decode(errors="replace")
    except FileNotFoundError:
        return ""
    lines = [line.rsplit("\r", 1)[-1] for line in text.replace("\r\n", "\n").split("\n")]
    return "\n".join(line for line in lines if line.strip())[-LOG_TAIL_CHARS:]


def run_job(folder: Path) -> int:
    """The runner: run the job's subcommand in this process group and record its exit code."""
    job = Job(**json.loads(read_document(folder / "job.json")))
    command = [sys.executable, "-m", "workbench.cli", *job.args]
    print("$ smpc2rl " + " ".join(job.args), flush=True)
    code = subprocess.call(command)
    if not (folder / "exit.json").exists():  # a cancel already wrote it
        write_atomic(folder / "exit.json", json.dumps({"code": code}))
    return code


if __name__ == "__main__":
    sys.exit(run_job(Path(sys.argv[1])))
