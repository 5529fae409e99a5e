"""What every test shares: one learner thread, and the toy preset's two long runs.

Torch runs one intra-op thread, as the CLI does (MuJoCo's thread pool owns the cores):
on a machine whose other core is busy, a second torch thread spins on a barrier for
every small op and slows training by orders of magnitude.

`toy_preset_run` (`smpc2rl run-preset toy_push_cpu --budget small`) and
`toy_no_expert_run` (the same preset's TD3 without expert data) start in the background
once collection shows that a selected test needs them; the tests that read them run
last, so the rest of the suite runs beside them.
The CLI's tests check the preset run and its resumes; the learning test compares the two
training curves.

A test that runs the CLI in process configures the project's loggers as a command does
(their own handler, no propagation); each test starts with them as pytest left them, so
`caplog` sees their records whatever ran before.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from tasks.logs import PACKAGES
from tests.toy_run import Background, Finished, start_no_expert_training, start_preset_run

torch.set_num_threads(1)

_STARTERS = {"toy_preset_run": start_preset_run, "toy_no_expert_run": start_no_expert_training}
_RUNS: dict[str, Background] = {}


@pytest.fixture(autouse=True)
def _project_loggers_as_pytest_left_them() -> Iterator[None]:
    loggers = [logging.getLogger(name) for name in PACKAGES]
    saved = [(logger.handlers[:], logger.level, logger.propagate) for logger in loggers]
    for logger in loggers:
        logger.handlers, logger.level, logger.propagate = [], logging.NOTSET, True
    yield
    for logger, (handlers, level, propagate) in zip(loggers, saved, strict=True):
        logger.handlers, logger.level, logger.propagate = handlers, level, propagate


def _needs_a_toy_run(item: pytest.Item) -> bool:
    return bool(_STARTERS.keys() & set(getattr(item, "fixturenames", ())))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tests that wait for a toy run go last, so the rest of the suite runs beside it."""
    waiting = [item for item in items if _needs_a_toy_run(item)]
    items[:] = [item for item in items if not _needs_a_toy_run(item)] + waiting


def pytest_collection_finish(session: pytest.Session) -> None:
    wanted = {name for item in session.items for name in getattr(item, "fixturenames", ()) if name in _STARTERS}
    if not wanted:
        return
    folder = Path(tempfile.mkdtemp(prefix="smpc2rl-toy-runs-"))
    for name in sorted(wanted):
        _RUNS[name] = _STARTERS[name](folder / name)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    for run in _RUNS.values():
        run.stop()
    if _RUNS and exitstatus == 0:  # a failed session keeps the runs' folders to look at
        shutil.rmtree(next(iter(_RUNS.values())).out.parent, ignore_errors=True)


@pytest.fixture(scope="session")
def toy_preset_run() -> Finished:
    return _RUNS["toy_preset_run"].wait()


@pytest.fixture(scope="session")
def toy_no_expert_run() -> Finished:
    return _RUNS["toy_no_expert_run"].wait()
