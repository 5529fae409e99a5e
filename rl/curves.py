"""A run's training curves as TensorBoard event files, beside its `metrics.jsonl`.

`metrics.jsonl` is the record scripts and the page read; TensorBoard is where people
look at curves, and `tensorboard --logdir runs/` finds every run under a folder, a page
job's included, because each run writes its events into its own folder. The writer
needs the `tensorboard` package (the `tensorboard` extra); without it a run says so once
and trains on, since curves are a view of the record, not the record.
"""

from __future__ import annotations

import functools
import logging
from pathlib import Path

log = logging.getLogger(__name__)

# TensorBoard tag -> the evaluation record's key (rl.trainer), grouped as the dashboard
# shows them. Keys that a record lacks (no loss before learning starts) or holds as None
# (no mean time where nothing succeeded) are left out of that step.
CURVES = {
    "eval/success_rate": "success_rate",
    "eval/completion_time_mean_s": "completion_time_mean_s",
    "eval/crash_rate": "crash_rate",
    "explore/success_share": "explore_success_share",
    "explore/crash_share": "explore_crash_share",
    "data/expert_fraction": "expert_fraction",
    "critic/q_mean": "q_mean",
    "critic/q_min": "q_min",
    "critic/q_max": "q_max",
    "loss/critic": "critic_loss",
    "loss/actor": "actor_loss",
    "speed/transitions_per_s": "env_steps_per_s",  # the record's name; it counts every world's steps
    "speed/gradient_steps_per_s": "gradient_steps_per_s",
}


class TrainingCurves:
    """Writes each evaluation record's curves at its environment step. The writer opens
    at the first record (a call with nothing to train leaves no empty event file) and
    drops whatever an earlier writer in the folder wrote at or past that step
    (`purge_step`): a run resumed from its checkpoint re-evaluates the steps a killed run
    had already written, and a curve never doubles back on itself."""

    def __init__(self, folder: Path, enabled: bool = True) -> None:
        self.folder = folder
        self.enabled = enabled  # False on data-parallel ranks other than 0: rank 0 writes the run's record
        self._writer = None

    def add(self, record: dict) -> None:
        step = int(record["env_steps"])
        if self._writer is None and self.enabled:
            self._writer = _writer(self.folder, purge_step=step)
            self.enabled = self._writer is not None
        if self._writer is None:
            return
        for tag, key in CURVES.items():
            value = record.get(key)
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                self._writer.add_scalar(tag, float(value), step)
        self._writer.flush()  # a curve is current while the run goes on, and survives a kill

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def _writer(folder: Path, purge_step: int) -> object | None:
    """TensorBoard's writer, or None where it cannot be imported: missing (ImportError) or
    broken (an old protobuf raises others). Training goes on; the record has every number."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception as error:  # any import failure costs only the curves
        _say_unavailable(f"{type(error).__name__}: {error}")
        return None
    return SummaryWriter(log_dir=str(folder), purge_step=purge_step)


@functools.cache
def _say_unavailable(reason: str) -> None:
    """Once per process, not once per run of a `tune` or `ablate`."""
    log.warning("no TensorBoard curves (%s); pip install -e '.[tensorboard]' adds them", reason)
