"""The teacher on a policy's very episodes, and the two compared episode by episode."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from costs.registry import cost_model
from tasks import episode_starts
from tasks.registry import make_task
from workbench.planning.loop import PlanningLoop
from workbench.planning.same_episodes import StoredTeacherRefused, paired, stored_teacher
from workbench.planning.smpc import PlannerConfig


def test_the_planning_loop_runs_the_given_starts_in_order_and_says_which_episode_ended() -> None:
    task = make_task("toy_push")
    starts = episode_starts.draw(task, 3, seed=5)
    loop = PlanningLoop(task, cost_model("toy_push"), PlannerConfig(samples_per_tile=16, horizon_steps=20), parallel=2)
    loop.restart(torch.arange(2), starts[:2])
    assert torch.equal(loop.plant.get_state(), starts[:2])
    begun: list[torch.Tensor] = []
    restart = loop.restart

    def recording(worlds: torch.Tensor, rows: torch.Tensor | None = None) -> None:
        restart(worlds, rows)
        assert torch.equal(loop.plant.get_state(worlds), rows)  # each new episode starts from its row
        begun.append(rows)

    loop.restart = recording
    stats = loop.run(3, progress=False, starts=starts)
    assert torch.equal(torch.cat(begun), starts)  # the first two side by side, then the third
    assert sorted(outcome.episode for outcome in stats.episode_outcomes) == [0, 1, 2]
    with pytest.raises(ValueError, match="starts has 3 rows for 4 episodes"):
        loop.run(4, progress=False, starts=starts)


def test_paired_compares_only_the_episodes_both_solved() -> None:
    result = paired([1.0, None, 2.0, 3.0], [2.0, 2.0, None, 2.0])
    assert result["episodes_both_solved"] == 2
    assert result["policy_time_mean_s"] == 2.0 and result["teacher_time_mean_s"] == 2.0
    assert result["policy_faster_share"] == 0.5 and result["policy_time_ratio"] == 1.0
    assert paired([None], [1.0]) == {"episodes_both_solved": 0}
    with pytest.raises(ValueError, match="2 policy episodes against 1"):
        paired([1.0, 1.0], [1.0])


def test_a_stored_teacher_stands_for_a_policy_that_differs_only_in_what_its_actor_sees() -> None:
    stored = {
        "task": "spot_box_push",
        "task_config": {},
        "teacher_on_same_episodes": {"episode_times_s": [2.5, None, 3.0]},
        "teacher_preset": "spot_box_push_cpu_floor",
    }
    wider_view = {"actor_sees_box_velocity": True}
    teacher = stored_teacher(Path("t.json"), stored, "spot_box_push", wider_view, seed=100, episodes=2)
    assert teacher["episode_times_s"] == [2.5, None] and teacher["success_rate"] == 0.5
    with pytest.raises(StoredTeacherRefused, match=r"task_config\.success_radius_m"):
        stored_teacher(Path("t.json"), stored, "spot_box_push", {"success_radius_m": 0.1}, seed=100, episodes=2)
