"""A trained policy and its teacher from the same start, without a page: the Compare panel's work."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from costs.registry import cost_model
from deploy.export import export_policy
from rl.run import TrainingRun
from tasks import episode_starts
from tasks.env import Env
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from tests.workbench.tiny_training import TINY_TRAINING
from workbench.pipeline.compare import (
    Cancelled,
    Comparison,
    EpisodePair,
    Side,
    histogram,
    load_policy,
    summarize,
    trained_preset,
)
from workbench.pipeline.training import train_preset
from workbench.planning.loop import PlanningLoop
from workbench.planning.sim_spec import CPU_SIM, SimSpec
from workbench.planning.smpc import PlannerConfig
from workbench.presets import InvalidPreset, Preset, save_preset

PRESET = Preset(
    name="toy_compare",
    task="toy_push",
    planner=PlannerConfig(samples_per_tile=16, horizon_steps=20),
    training=TINY_TRAINING,
)
OUTCOMES = {"success", "crash", "time limit", "diverged"}


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A toy run of ten env steps, trained from PRESET, with its policy exported to ONNX."""
    out = tmp_path_factory.mktemp("compare") / "run"
    train_preset(PRESET, TrainingRun(out, 10, progress=False), expert_mixing=False)
    export_policy(out / "checkpoint.pt", "onnx")
    return out


def _comparison(policy_file: Path, episodes: int = 2, sim: SimSpec = CPU_SIM) -> Comparison:
    return Comparison(load_policy(policy_file), cost_model("toy_push"), PRESET.planner, sim, episodes, seed=100)


def test_a_pair_starts_both_sides_from_the_same_row_and_records_each_to_its_end(run: Path) -> None:
    comparison = _comparison(run / "checkpoint.pt")
    pair = comparison.pair(0)
    assert np.array_equal(pair.policy.qpos[0], pair.teacher.qpos[0])
    probe = Env(comparison.task)
    probe.start(comparison.starts[:1])
    assert np.allclose(pair.policy.qpos[0], probe.sim.qpos[0].double().numpy())
    for side in (pair.policy, pair.teacher):
        assert side.outcome in OUTCOMES and side.succeeded == (side.outcome == "success")
        assert len(side.qpos) == round(side.length_s / CONTROL_DT) + 1  # the start, then one frame per step
        assert side.qpos.shape[1] == comparison.env.model.nq
    assert pair.goal.shape == (3,) and pair.object_size_scale > 0


def test_recording_the_teacher_does_not_change_its_episode(run: Path) -> None:
    """The teacher's side is the planning loop's own episode on that start row."""
    pair = _comparison(run / "checkpoint.pt").pair(0)
    task = make_task("toy_push")
    loop = PlanningLoop(task, cost_model("toy_push"), PRESET.planner, parallel=1)
    stats = loop.run(1, progress=False, starts=episode_starts.draw(task, 1, seed=100))
    (outcome,) = stats.episode_outcomes
    assert (outcome.succeeded, outcome.length_s) == (pair.teacher.succeeded, pair.teacher.length_s)


def test_the_exported_policy_plays_the_episode_its_checkpoint_plays(run: Path) -> None:
    exported = _comparison(run / "policy.onnx").pair(1)
    checkpoint = _comparison(run / "checkpoint.pt").pair(1)
    assert exported.policy.outcome == checkpoint.policy.outcome
    assert exported.policy.qpos.shape == checkpoint.policy.qpos.shape
    assert np.allclose(exported.policy.qpos, checkpoint.policy.qpos, atol=1e-4)


def test_a_stop_request_cancels_a_pair(run: Path) -> None:
    comparison = _comparison(run / "checkpoint.pt")
    with pytest.raises(Cancelled):
        comparison.pair(0, should_stop=lambda: True)
    policy_steps = len(comparison.pair(0).policy.qpos) - 1  # it asks once before each step
    calls = iter(range(10**6))
    with pytest.raises(Cancelled):  # during the teacher's episode, once the policy's is over
        comparison.pair(0, should_stop=lambda: next(calls) > policy_steps + 2)
    assert len(comparison.pair(0).policy.qpos) - 1 == policy_steps  # and the next pair runs as before


def test_the_runs_preset_is_found_by_name_and_hash(run: Path, tmp_path: Path) -> None:
    policy = load_policy(run / "best.pt")
    assert (policy.preset, policy.preset_hash) == (PRESET.name, PRESET.content_hash)
    assert load_policy(run / "policy.onnx").preset == PRESET.name
    save_preset(PRESET, tmp_path)
    assert trained_preset(policy, (tmp_path / "empty", tmp_path)).content_hash == PRESET.content_hash
    edited = PRESET.model_copy(update={"weights": {"puck_to_goal": 1.0}})
    other = tmp_path / "other"
    other.mkdir()
    save_preset(edited, other)
    with pytest.raises(InvalidPreset, match=r"preset toy_compare \(hash \w+\) of best.pt is not in"):
        trained_preset(policy, (other,))


def test_a_file_that_is_no_policy_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="a policy is a run's checkpoint"):
        load_policy(tmp_path / "dataset.npz")


def _side(time_s: float | None) -> Side:
    """A side that solved its episode in `time_s`, or ran into the toy's 2 s limit (None)."""
    if time_s is None:
        return Side(np.zeros((1, 1)), False, 2.0, "time limit")
    return Side(np.zeros((1, 1)), True, time_s, "success")


def _pair(episode: int, policy_s: float | None, teacher_s: float | None) -> EpisodePair:
    return EpisodePair(episode, _side(policy_s), _side(teacher_s), np.zeros(3), 1.0)


def test_the_table_counts_each_side_and_pairs_only_what_both_solved() -> None:
    pairs = [_pair(0, 1.0, 2.0), _pair(1, None, 1.5), _pair(2, 3.0, 2.0), _pair(3, 0.5, None)]
    summary = summarize(pairs)
    assert (summary.episodes, summary.policy.count, summary.teacher.count) == (4, 3, 3)
    assert (summary.policy.mean_s, summary.policy.std_s) == pytest.approx((1.5, (3.5 / 3) ** 0.5))
    assert summary.teacher.mean_s == pytest.approx(11 / 6)
    assert summary.paired["episodes_both_solved"] == 2
    assert summary.paired["policy_time_ratio"] == 1.0 and summary.paired["policy_faster_share"] == 0.5


def test_the_histogram_bins_the_solved_times_of_both_sides_on_shared_edges() -> None:
    pairs = [_pair(0, 1.0, 2.0), _pair(1, None, 1.5), _pair(2, 3.0, 2.0)]
    edges, policy, teacher = histogram(pairs, bins=4)
    assert edges[0] == 1.0 and edges[-1] >= 3.0
    assert policy.sum() == 2 and teacher.sum() == 3
    assert policy[-1] == 1  # the slowest success falls inside the last bin
    edges, policy, teacher = histogram([_pair(0, None, None)], bins=3)
    assert policy.sum() == teacher.sum() == 0 and edges[-1] > edges[0]


@pytest.mark.slow
def test_a_pair_runs_on_the_warp_backend(run: Path) -> None:
    """On warp (its CPU device here; compiling the scene's kernels takes a while)."""
    pair = _comparison(run / "checkpoint.pt", episodes=1, sim=SimSpec("warp")).pair(0)
    assert np.allclose(pair.policy.qpos[0], pair.teacher.qpos[0])
    for side in (pair.policy, pair.teacher):
        assert side.outcome in OUTCOMES and len(side.qpos) == round(side.length_s / CONTROL_DT) + 1
