"""One convention for completion-time statistics, wherever a table reports them."""

from __future__ import annotations

import pytest

from rl.completion import completion_times


def test_mean_and_population_std_of_the_successes_none_without_any() -> None:
    stats = completion_times([1.0, 2.0, 3.0])
    assert stats.mean_s == 2.0 and stats.std_s == pytest.approx((2 / 3) ** 0.5) and stats.count == 3
    assert completion_times([2.5]).std_s == 0.0
    assert completion_times([]).rounded() == {"completion_time_mean_s": None, "completion_time_std_s": None}
    assert completion_times([1.0, 2.0]).rounded(1) == {"completion_time_mean_s": 1.5, "completion_time_std_s": 0.5}
