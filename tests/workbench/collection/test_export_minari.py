"""A Minari export carries the task's Gymnasium spec: the dataset gives back a working environment."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workbench.collection.collect import CollectSettings, collect
from workbench.collection.export import export_dataset
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset

minari = pytest.importorskip("minari")

SMALL = PlannerConfig(samples_per_tile=16, horizon_steps=30, control_points=6, execution_steps=10)


def test_minari_recovers_an_environment_whose_spaces_match_the_dataset(tmp_path: Path, monkeypatch) -> None:
    dataset_folder = tmp_path / "toy"
    preset = Preset(name="toy_small", task="toy_push", planner=SMALL)
    collect(preset, CollectSettings(samples=60, tiles=2, progress=False), dataset_folder)
    out = tmp_path / "minari"
    export_dataset(dataset_folder, "minari", out)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out))
    dataset = minari.load_dataset("smpc2rl/toy-push/toy-small-v0")
    assert dataset.spec.env_spec is not None and dataset.spec.env_spec.id == "smpc2rl/ToyPush-v0"

    env = dataset.recover_environment()
    assert env.observation_space == dataset.observation_space
    assert env.action_space == dataset.action_space
    observation, _ = env.reset(seed=0)
    assert env.observation_space.contains(observation)
    episode = next(dataset.iterate_episodes())
    observation, reward, terminated, truncated, _ = env.step(episode.actions[0])
    assert env.observation_space.contains(observation)
    assert reward == -1.0 and not (terminated or truncated)  # sparse: -1 until the goal; one step ends nothing
    assert set(np.unique(episode.rewards)) <= {0.0, -1.0}
    env.close()


def test_minari_recovers_the_task_config_the_dataset_was_collected_with(tmp_path: Path, monkeypatch) -> None:
    dataset_folder = tmp_path / "toy"
    preset = Preset(name="toy_wide", task="toy_push", task_config={"success_radius_m": 0.2}, planner=SMALL)
    collect(preset, CollectSettings(samples=30, tiles=2, progress=False), dataset_folder)
    out = tmp_path / "minari"
    export_dataset(dataset_folder, "minari", out)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out))
    env = minari.load_dataset("smpc2rl/toy-push/toy-wide-v0").recover_environment()
    assert env.unwrapped.env.task.config.success_radius_m == 0.2
    env.close()
