"""`--task-config` files lay over the preset's task config, and over each other in order."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from workbench.cli.ranges import add_range_flags, task_config_changes
from workbench.presets import InvalidPreset


def _parsed(*flags: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_range_flags(parser)
    return parser.parse_args(list(flags))


def test_later_files_lay_over_earlier_ones_key_by_key(tmp_path: Path) -> None:
    wide, radius = tmp_path / "wide.json", tmp_path / "radius.json"
    wide.write_text(json.dumps({"box_distance_m": {"low": 0.8, "high": 1.7}, "success_radius_m": 0.1}))
    radius.write_text(json.dumps({"success_radius_m": 0.15, "box_distance_m": {"high": 1.9}}))
    changes = task_config_changes(_parsed("--task-config", str(wide), "--task-config", str(radius)))
    assert changes == {"box_distance_m": {"low": 0.8, "high": 1.9}, "success_radius_m": 0.15}
    assert task_config_changes(_parsed()) == {}


def test_a_file_that_is_not_an_object_is_refused_by_name(tmp_path: Path) -> None:
    good, bad = tmp_path / "good.json", tmp_path / "bad.json"
    good.write_text("{}")
    bad.write_text("[1, 2]")
    with pytest.raises(InvalidPreset, match=r"bad\.json: must hold a JSON object"):
        task_config_changes(_parsed("--task-config", str(good), "--task-config", str(bad)))
