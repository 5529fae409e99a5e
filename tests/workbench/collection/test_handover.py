"""Recovery data: the teacher's episodes from where a trained policy hands over, recorded,
resumed only with the same policy, and joined to the expert buffer in training or kept in
a buffer of its own past the phase-out."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from rl.dataset import DatasetError, joined_replays, load_manifest, load_replay
from rl.run import TrainingRun
from tasks.env import Env
from tasks.registry import make_task
from tests.workbench.tiny_training import TINY_TRAINING
from workbench.collection.collect import CollectSettings, collect
from workbench.collection.handover import Handover, PolicyStarts
from workbench.pipeline.training import train_preset
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset

PRESET = Preset(
    name="toy_recovery",
    task="toy_push",
    planner=PlannerConfig(samples_per_tile=16, horizon_steps=20),
    training=TINY_TRAINING,
)


@pytest.fixture(scope="module")
def policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("recovery") / "policy"
    train_preset(PRESET, TrainingRun(out, 10, progress=False), expert_mixing=False)
    return out / "checkpoint.pt"


def test_a_handover_leaves_each_world_where_the_policy_took_it_within_the_steps_it_ran(policy: Path) -> None:
    task = make_task("toy_push")
    env = Env(task, "mujoco", nworld=4, seed=3)
    env.reset()
    starts = env.get_state()
    handover = Handover(PolicyStarts(policy, max_steps=30), "toy_push", seed=0).advance(env, torch.arange(4))
    assert handover.shape == (4,) and bool((handover >= 0).all()) and bool((handover <= 30).all())
    assert torch.equal(env.steps, handover)  # the episode's clock stands at the handover
    moved = handover > 0
    assert moved.any()
    assert not torch.equal(env.get_state()[moved], starts[moved])
    assert torch.equal(env.goal, starts[:, -7:-4].float())  # same episodes: goals kept


def test_a_policy_of_another_task_is_refused(policy: Path) -> None:
    with pytest.raises(ValueError, match="a policy for toy_push, not for spot_reach"):
        Handover(PolicyStarts(policy, max_steps=5), "spot_reach", seed=0)


def test_recovery_data_is_the_teachers_from_the_handover_on_and_trains_beside_the_dataset(
    policy: Path, tmp_path: Path
) -> None:
    plain = collect(PRESET, CollectSettings(samples=120, tiles=2, progress=False), tmp_path / "teacher")
    starts = PolicyStarts(policy, max_steps=25)
    settings = CollectSettings(samples=120, tiles=2, progress=False, policy_starts=starts)
    recovery = collect(PRESET, settings, tmp_path / "recovery")
    assert plain.policy_starts is None and recovery.policy_starts == starts.record()
    arrays = load_replay(tmp_path / "recovery")
    first_steps = [int(arrays["step"][arrays["episode_id"] == e].min()) for e in arrays["episode_id"].unique()]
    assert any(step > 0 for step in first_steps)  # stored from the handover, with the episode's step index
    with pytest.raises(DatasetError, match="policy starts"):
        collect(PRESET, CollectSettings(samples=240, tiles=2, progress=False), tmp_path / "recovery")
    joined = joined_replays(load_replay(tmp_path / "teacher"), arrays)
    assert len(set(joined["episode_id"].tolist())) == plain.episodes + recovery.episodes
    run = tmp_path / "run"
    train_preset(
        PRESET, TrainingRun(run, 10, dataset=tmp_path / "teacher", recovery=tmp_path / "recovery", progress=False)
    )
    recorded = json.loads((run / "run.json").read_text())
    assert recorded["recovery_dataset"] == str(tmp_path / "recovery")
    assert recorded["teacher"] == load_manifest(tmp_path / "teacher").statistics.summary()
    apart = tmp_path / "apart"  # the recovery data in a buffer of its own, past the phase-out
    train_preset(
        PRESET,
        TrainingRun(apart, 10, dataset=tmp_path / "teacher", recovery=tmp_path / "recovery", progress=False),
        recovery_fraction=0.25,
    )
    assert json.loads((apart / "run.json").read_text())["config"]["recovery_fraction"] == 0.25
    with pytest.raises(ValueError, match="needs a --recovery-dataset"):
        train_preset(PRESET, TrainingRun(tmp_path / "none", 10, dataset=tmp_path / "teacher"), recovery_fraction=0.25)
    with pytest.raises(ValueError, match="began at the task's starts"):
        train_preset(
            PRESET, TrainingRun(tmp_path / "again", 10, dataset=tmp_path / "teacher", recovery=tmp_path / "teacher")
        )
