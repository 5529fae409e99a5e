"""Training curves as TensorBoard event files: what metrics.jsonl says, read back with
TensorBoard's own reader, through a resume and an interrupted run's leftovers."""

from __future__ import annotations

import json
import logging
import shutil
import sys
import time
from pathlib import Path

import pytest

from rl import curves
from rl.config import TD3Config
from rl.curves import CURVES
from rl.dataset import load_replay
from rl.trainer import Trainer
from tasks.registry import make_task
from tests.workbench.tiny_training import TINY_TRAINING


def _trainer(tmp_path: Path, expert: Path | None, **overrides: object) -> Trainer:
    data = load_replay(expert) if expert is not None else None
    config = TD3Config(**{**TINY_TRAINING, **overrides})
    return Trainer(make_task("toy_push"), config, tmp_path / "run", expert=data, device="cpu")


event_accumulator = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")


def _curves(folder: Path) -> event_accumulator.EventAccumulator:
    events = event_accumulator.EventAccumulator(str(folder))
    events.Reload()
    return events


def _records(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "metrics.jsonl").read_text().splitlines()]


def test_every_evaluation_is_a_point_of_each_curve_at_its_step(tmp_path: Path, expert: Path) -> None:
    trainer = _trainer(tmp_path, expert)
    trainer.train(30, progress=False)
    run = tmp_path / "run"
    assert list(run.glob("events.out.tfevents.*")), "the event file sits beside metrics.jsonl"
    events, records = _curves(run), _records(run)
    written = {tag for tag, key in CURVES.items() if any(r.get(key) is not None for r in records)}
    assert {"eval/success_rate", "data/expert_fraction", "critic/q_mean", "loss/critic"} <= written
    assert set(events.Tags()["scalars"]) == written
    for tag in written:
        key = CURVES[tag]
        points = events.Scalars(tag)
        assert [p.step for p in points] == [r["env_steps"] for r in records if r.get(key) is not None], tag
        assert [p.value for p in points] == pytest.approx([r[key] for r in records if r.get(key) is not None]), tag


def test_a_resume_continues_the_curves_and_drops_what_a_killed_run_wrote_past_its_checkpoint(
    tmp_path: Path, expert: Path
) -> None:
    """TensorBoard reads a folder's event files in the order of their names, which start
    with the writer's second: the sleeps keep one writer per second, as separate runs are."""
    run = tmp_path / "run"
    trainer = _trainer(tmp_path, expert, checkpoint_interval=20)
    trainer.train(20, progress=False)
    shutil.copy(run / "checkpoint.pt", tmp_path / "at_20.pt")
    time.sleep(1.1)
    trainer.train(30, progress=False)  # evaluated at 30, then "killed": its checkpoint is lost
    time.sleep(1.1)
    resumed = _trainer(tmp_path, expert, checkpoint_interval=20)
    resumed.load(tmp_path / "at_20.pt")
    resumed.train(40, progress=False)
    steps = [point.step for point in _curves(run).Scalars("eval/success_rate")]
    assert steps == [10, 20, 30, 40]  # 30 once: the resumed run's, the killed run's purged


def test_without_the_tensorboard_package_a_run_says_so_and_trains_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # importing it raises ModuleNotFoundError
    curves._say_unavailable.cache_clear()
    trainer = _trainer(tmp_path, None)
    with caplog.at_level(logging.INFO, logger="rl"):
        trainer.train(20, progress=False)
    told = [r for r in caplog.records if r.getMessage().startswith("no TensorBoard curves (ModuleNotFoundError")]
    assert len(told) == 1 and told[0].levelno == logging.WARNING  # once, not once per evaluation
    assert not list((tmp_path / "run").glob("events.out.tfevents.*"))
    assert len(_records(tmp_path / "run")) == 2


def test_each_evaluation_is_one_log_line_and_verbose_adds_its_timings(
    tmp_path: Path, expert: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.DEBUG, logger="rl"):
        _trainer(tmp_path, expert).train(20, progress=False)
    told = [(r.levelno, r.getMessage()) for r in caplog.records if r.getMessage().startswith("step ")]
    assert [level for level, _ in told] == [logging.INFO, logging.DEBUG] * 2
    assert told[0][1].startswith("step 10: success ") and "expert share 0.50" in told[0][1]
    assert told[1][1].startswith("step 10: explore ") and "gradient steps/s" in told[1][1]
