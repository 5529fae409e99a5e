"""A small toy_push expert dataset, collected once for the TD3 tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.collection.collect import CollectSettings, collect
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset


@pytest.fixture(scope="session")
def expert(tmp_path_factory: pytest.TempPathFactory) -> Path:
    preset = Preset(name="toy_td3", task="toy_push", planner=PlannerConfig(samples_per_tile=16, horizon_steps=30))
    out = tmp_path_factory.mktemp("expert") / "toy"
    collect(preset, CollectSettings(samples=200, tiles=4, shard_samples=200, progress=False), out)
    return out
