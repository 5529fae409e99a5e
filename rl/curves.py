"""A run's training curves as TensorBoard event files, beside its `metrics.jsonl`.

`metrics.jsonl` is the record scripts and the page read; TensorBoard is where people
look at curves, and `tensorboard --logdir runs/` finds every run under a folder, a page
job's included, because each run writes its events into its own folder. The writer
needs the `tensorboard` package (`pip install 'smpc2rl[tensorboard]'`); without it a run
says so once and trains on, since curves are a view of the record, not the record.
"""

from __future__ import annotations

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
    "speed/env_steps_per_s": "env_steps_per_s",
    "speed/gradient_steps_per_s": "gradient_steps_per_s",
}


class TrainingCurves:
    """Writes each evaluation record's curves at its environment step. A resumed run
    starts at its checkpoint's step (`first_step`) and drops whatever an interrupted run
    had written past it (`purge_step`), so a curve never doubles back on itself."""

    def __init__(self, folder: Path, first_step: int, enabled: bool = True) -> None:
        self._writer = None
        if not enabled:  # a data-parallel rank other than 0: rank 0 writes the run's record
            return
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:  # torch raises this where the tensorboard package is missing
            log.info("no TensorBoard curves: the tensorboard package is not installed (smpc2rl[tensorboard])")
            return
        # The checkpoint a run resumes from was saved after its step's evaluation was written.
        self._writer = SummaryWriter(log_dir=str(folder), purge_step=first_step + 1 if first_step > 0 else None)

    def add(self, record: dict) -> None:
        if self._writer is None:
            return
        step = int(record["env_steps"])
        for tag, key in CURVES.items():
            value = record.get(key)
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                self._writer.add_scalar(tag, float(value), step)
        self._writer.flush()  # a curve is current while the run goes on, and survives a kill

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
