"""A preset that breaks a bound says the field, the bound it broke and the whole range; a
field of the optimizer's config is named as the file names it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from workbench.presets import InvalidPreset, load_preset

ROOT = Path(__file__).resolve().parents[2]
BASE = load_preset(ROOT / "presets" / "toy_push_cpu.json").model_dump(mode="json")  # as a preset writes it


@pytest.mark.parametrize(
    ("section", "key", "value", "expected"),
    [
        ("planner", "samples_per_tile", 0, "planner.samples_per_tile: Input should be greater than or equal to 1"
         " (allowed: [1, 65536])"),
        ("training", "batch_size", 0, "training.batch_size: Input should be greater than or equal to 2"
         " (allowed: [2, 1048576])"),
        ("weights", "puck_to_goal", 50.0, "weights.puck_to_goal: Input should be less than or equal to 20"
         " (allowed: [0, 20])"),
        ("planner", "optimizer", {"name": "cem", "elite_fraction": 2},
         "planner.optimizer.elite_fraction: Input should be less than or equal to 1 (allowed: (0, 1])"),
    ],
)  # fmt: skip
def test_a_bound_error_names_the_field_and_its_whole_range(
    tmp_path: Path, section: str, key: str, value: object, expected: str
) -> None:
    preset = {**BASE, section: {**BASE.get(section, {}), key: value}}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(preset))
    with pytest.raises(InvalidPreset) as error:
        load_preset(path)
    assert expected in str(error.value)
