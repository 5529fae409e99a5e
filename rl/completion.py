"""Completion-time statistics: one convention for every table of a policy's or a teacher's times.

Evaluations, the planning loop, sim-to-sim, the ablation grid and the same-episode
comparisons all report "mean +- std" of completion times, and a table that puts two of
them side by side must mean the same thing by both. Here: the successful episodes'
times, their mean and population standard deviation (`statistics.pstdev`, numpy's
default); one success has a spread of 0; no success has neither (None). Callers round
only where they show a number.
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class CompletionTimes:
    mean_s: float | None
    std_s: float | None
    count: int

    def rounded(self, digits: int = 3) -> dict[str, float | None]:
        """The two numbers as every report's JSON names them."""
        return {
            "completion_time_mean_s": None if self.mean_s is None else round(self.mean_s, digits),
            "completion_time_std_s": None if self.std_s is None else round(self.std_s, digits),
        }


def completion_times(times: Iterable[float]) -> CompletionTimes:
    values = list(times)
    if not values:
        return CompletionTimes(None, None, 0)
    return CompletionTimes(statistics.fmean(values), statistics.pstdev(values), len(values))
