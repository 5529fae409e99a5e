"""The live planning session behind the page: edits land at the next replan, never mid-plan."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import torch
from pydantic import ValidationError

from costs.registry import cost_model
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from workbench.planning.live import (
    ADAPT_AFTER_REPLANS,
    MAX_LEAD_SHARE,
    MIN_ADAPTIVE_SAMPLES,
    LivePlanner,
    _ghost_steps,
    _mode_switch,
    pace,
    real_time_replan_s,
)
from workbench.planning.sim_spec import SimSpec
from workbench.planning.smpc import PlannerConfig
from workbench.presets import load_preset

PRESET = Path(__file__).resolve().parents[3] / "presets" / "toy_push_cpu.json"


def live_planner(samples: int, **options: object) -> LivePlanner:
    """The live planner of toy_push_cpu at K=`samples`, built as the page builds it."""
    preset = load_preset(PRESET)
    task, cost = make_task(preset.task, preset.task_config), cost_model(preset.task, preset.weights)
    return LivePlanner(task, cost, preset.planner.model_copy(update={"samples_per_tile": samples}), **options)


@pytest.fixture
def live() -> LivePlanner:
    return live_planner(8)


def test_a_weight_edit_waits_for_the_next_replan(live: LivePlanner) -> None:
    live.run_once()
    index = type(live.cost).term_names().index("effort")
    live.set_weights({"effort": 1.5})
    assert float(live.smpc.weights[index]) == pytest.approx(0.05)  # queued, not applied mid-plan
    snapshot = live.run_once()
    assert float(live.smpc.weights[index]) == pytest.approx(1.5)
    assert snapshot.term_costs.keys() == set(type(live.cost).term_names())


def test_bad_edits_are_rejected_at_once_naming_the_field(live: LivePlanner) -> None:
    with pytest.raises(ValidationError, match="effort"):
        live.set_weights({"effort": 99.0})
    with pytest.raises(ValidationError, match="execution_steps"):
        live.set_planner(execution_steps=500)


def test_changing_k_rebuilds_the_rollouts_and_keeps_planning(live: LivePlanner) -> None:
    live.run_once()
    live.set_planner(samples_per_tile=12)
    snapshot = live.run_once()
    assert live.rollouts.nworld == 12 and snapshot.costs.shape == (12,)
    assert snapshot.trace.points.shape[:3] == (1, 12, live.config.horizon_steps)


def test_goal_edits_reach_the_plant_and_reset_replays_the_episode(live: LivePlanner) -> None:
    start = live.plant.get_state().clone()
    live.run_once()
    live.set_goal((0.3, -0.2, 0.0))
    live.run_once()
    assert torch.allclose(live.plant.goal[0], torch.tensor([0.3, -0.2, 0.0]))
    live.reset(randomize=False)
    live._apply_pending()
    assert torch.allclose(live.plant.get_state(), start)


def test_ghosts_are_spread_over_the_horizon_and_mode_switches_warn() -> None:
    assert _ghost_steps(50, 3) == (16, 32, 49)
    assert _mode_switch([1, 1, 1]) is None
    assert "arm, legs" in _mode_switch([1, 2, 1])


def test_a_replan_starts_from_the_state_the_plant_reaches_when_it_takes_over(live: LivePlanner) -> None:
    live.plan_now()  # a new episode: planned from the state now
    for _ in range(3):
        live.execute_step()
    lead = live._lead  # as long as the first replan took
    view = live.plan_now()  # planned ahead: from the predicted state at view.first_step
    assert lead >= 1 and view.first_step == 3 + lead
    while live._plant_step < view.first_step:
        live.execute_step()
    assert torch.allclose(live.plant.get_state(), live.predictor.get_state(), atol=1e-5)
    live.execute_step()
    assert live._view is view  # the executor switched plans at that step


def test_a_replan_made_while_another_waits_predicts_through_the_switch_to_it(live: LivePlanner) -> None:
    live.plan_now()
    for _ in range(2):
        live.execute_step()
    waiting = live.plan_now()  # waits for its first step
    live._lead = waiting.first_step - live._plant_step + 4  # the next one takes over 4 steps after it
    latest = live.plan_now()  # from the state after 4 steps of the waiting plan
    assert live._upcoming == [waiting, latest]
    while live._plant_step < latest.first_step:
        live.execute_step()
    assert torch.allclose(live.plant.get_state(), live.predictor.get_state(), atol=1e-5)
    live.execute_step()
    assert live._view is latest and not live._upcoming


def test_a_slow_replan_slows_the_plant_unless_it_keeps_real_time() -> None:
    config = PlannerConfig(horizon_steps=50, execution_steps=10, control_points=10)
    buys_s = config.execution_steps * CONTROL_DT
    assert pace(0.5 * buys_s, config) == (CONTROL_DT, 6)  # faster than real time: 5.5 steps ahead
    period, lead = pace(2 * buys_s, config)  # slower: each plan still covers N_e steps, the plant slows
    assert lead == 10 and period == pytest.approx(CONTROL_DT * 2.2)
    assert pace(2 * buys_s, config, keep_real_time=True) == (CONTROL_DT, 22)  # the plan runs on instead
    longest = MAX_LEAD_SHARE * config.horizon_steps
    period, lead = pace(4 * buys_s, config, keep_real_time=True)  # past half a horizon: the tick stretches
    assert lead == longest and period == pytest.approx(CONTROL_DT * 1.1 * 40 / longest)


def test_coarser_sample_worlds_stay_coarse_when_k_changes() -> None:
    live = live_planner(8, sim=SimSpec.of(rollout_substeps=1))
    assert (live.rollouts.physics_substeps, live.rollouts.model.opt.timestep) == (1, 0.02)
    assert (live.plant.physics_substeps, live.plant.model.opt.timestep) == (2, 0.01)  # the plant keeps its physics
    live.run_once()
    live.set_planner(samples_per_tile=4)
    snapshot = live.run_once()
    assert live.rollouts.nworld == 4 and live.rollouts.physics_substeps == 1
    assert snapshot is not None


def test_adaptive_k_lowers_k_while_replans_are_slow_and_raises_it_back() -> None:
    live = live_planner(32, adaptive_samples=True)
    buys_s = real_time_replan_s(live.config)  # the longest replan the plant keeps real time through

    def slow() -> float:  # a machine where a replan's time is in proportion to K, 3x too slow at K=32
        return 3 * buys_s * live.smpc.config.samples_per_tile / 32

    for _ in range(ADAPT_AFTER_REPLANS):
        live._adapt_samples(slow())
    assert live.smpc.config.samples_per_tile < 32 and live.rollouts.nworld == live.smpc.config.samples_per_tile
    assert live.config.samples_per_tile == 32  # the user's K, what a frozen preset records
    for _ in range(100):
        live._adapt_samples(slow())
    assert live.smpc.config.samples_per_tile == MIN_ADAPTIVE_SAMPLES  # never below the floor
    while live.smpc.config.samples_per_tile < 32:
        live._adapt_samples(0.1 * buys_s)  # plenty of room
    assert live.smpc.config.samples_per_tile == 32  # never above the user's K
    for _ in range(2 * ADAPT_AFTER_REPLANS):
        live._adapt_samples(0.1 * buys_s)
    assert live.smpc.config.samples_per_tile == 32
    snapshot = live.run_once()
    assert snapshot.samples_per_tile == 32 and snapshot.costs.shape == (32,)


def test_a_lower_k_that_plans_no_faster_is_given_up() -> None:
    live = live_planner(32, adaptive_samples=True)
    slow_s = 2 * real_time_replan_s(live.config)
    for _ in range(ADAPT_AFTER_REPLANS):
        live._adapt_samples(slow_s)
    lowered = live.smpc.config.samples_per_tile
    assert lowered < 32
    for _ in range(ADAPT_AFTER_REPLANS):
        live._adapt_samples(0.95 * slow_s)  # barely faster: per-step overhead, not K, sets the time
    assert live.smpc.config.samples_per_tile == 32
    for _ in range(3 * ADAPT_AFTER_REPLANS):
        live._adapt_samples(slow_s)  # still slow, but lowering K was measured not to help
    assert live.smpc.config.samples_per_tile == 32
    live.set_planner(horizon_steps=30)  # new settings: worth trying again
    live._apply_pending()
    for _ in range(ADAPT_AFTER_REPLANS):
        live._adapt_samples(slow_s)
    assert live.smpc.config.samples_per_tile < 32


def test_without_adaptive_k_the_users_k_stays() -> None:
    live = live_planner(32, adaptive_samples=False)
    for _ in range(2 * ADAPT_AFTER_REPLANS):
        live._adapt_samples(10.0)
    assert live.smpc.config.samples_per_tile == 32


def test_no_snapshot_mixes_two_settings_while_k_and_t_change_under_the_running_loops() -> None:
    live = live_planner(8, realtime=False, adaptive_samples=False)
    seen: list[tuple[int, tuple[int, ...], tuple[int, ...]]] = []
    live.start()
    try:
        for samples, horizon in ((12, 30), (6, 40), (10, 25), (8, 50)):
            live.set_planner(samples_per_tile=samples, horizon_steps=horizon)
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and not live.error:
                snapshot = live.snapshot
                if snapshot is not None and snapshot.samples_per_tile == samples:
                    break
                if snapshot is not None:
                    seen.append((snapshot.samples_per_tile, snapshot.costs.shape, tuple(snapshot.trace.points.shape)))
                time.sleep(0.005)
            snapshot = live.snapshot
            assert snapshot.samples_per_tile == samples, live.error
            assert snapshot.trace.points.shape[2] == horizon
            seen.append((snapshot.samples_per_tile, snapshot.costs.shape, tuple(snapshot.trace.points.shape)))
    finally:
        live.stop()
    assert live.error is None
    for samples, costs_shape, points_shape in seen:
        assert costs_shape == (samples,) and points_shape[1] == samples
