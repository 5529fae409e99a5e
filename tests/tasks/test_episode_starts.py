"""Episode starts drawn from a seed alone, and a world restarted from one."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from pydantic import ValidationError

from tasks import episode_starts
from tasks.env import Env
from tasks.ranges import merged, widened
from tasks.registry import make_task

PRESETS = Path(__file__).resolve().parents[2] / "presets"


def test_episode_i_depends_on_the_seed_and_i_only() -> None:
    task = make_task("spot_box_push")
    five = episode_starts.draw(task, 5, seed=3)
    assert torch.equal(episode_starts.draw(task, 3, seed=3), five[:3])
    assert not torch.equal(episode_starts.draw(task, 3, seed=4), five[:3])
    assert len({tuple(row.tolist()) for row in five}) == 5


def test_a_world_started_from_a_row_is_that_episode_object_included() -> None:
    """Another env, other seed, other world: the same physics, goal and randomised box."""
    task = make_task("spot_box_push")
    source = Env(task, nworld=2, seed=11)
    rows = source.get_state()
    target = Env(task, nworld=3, seed=99)
    target.start(rows, [2, 0])
    assert torch.equal(target.get_state([2, 0]), rows)
    fields = target.sim.model_fields
    for name in ("body_mass", "geom_size", "geom_friction"):
        assert torch.allclose(fields[name][[2, 0]], source.sim.model_fields[name]), name
    assert not torch.allclose(fields["body_mass"][1], fields["body_mass"][0])
    before = target.get_state(1)
    target.start(rows[:1], [1])
    assert not torch.equal(target.get_state(1), before)


def test_the_shipped_wide_ranges_are_the_defaults_one_and_a_half_times_as_wide() -> None:
    shipped = json.loads((PRESETS / "ranges" / "spot_box_push_wide.json").read_text())
    wide = widened(make_task("spot_box_push").config, 1.5).model_dump(mode="json")
    shipped_config = make_task("spot_box_push", shipped).config.model_dump(mode="json")
    assert _leaves(shipped_config) == pytest.approx(_leaves(wide))
    preset = json.loads((PRESETS / "spot_box_push_cpu_wide.json").read_text())
    assert preset["task_config"] == shipped


@pytest.mark.parametrize("wide", ["spot_box_push_cpu_floor_wide", "spot_box_push_cpu_floor_wide_phase_out_40"])
def test_the_shipped_ranges_laid_over_a_wide_preset_give_the_default_episodes(wide: str) -> None:
    """A policy trained on the wide ranges is evaluated on the preset's ranges with this
    file; it must restore every range the wide preset changed, so that the episodes are
    the default preset's and a stored default-range teacher result compares with them."""
    shipped = json.loads((PRESETS / "ranges" / "spot_box_push_shipped.json").read_text())
    wide_preset = json.loads((PRESETS / f"{wide}.json").read_text())
    restored = make_task("spot_box_push", merged(wide_preset["task_config"], shipped)).config
    assert restored.model_dump(mode="json") == make_task("spot_box_push").config.model_dump(mode="json")


def test_overrides_merge_key_by_key_and_widening_past_a_bound_names_the_field() -> None:
    assert merged({"a": {"low": 0, "high": 1}, "b": 2}, {"a": {"high": 3}}) == {"a": {"low": 0, "high": 3}, "b": 2}
    with pytest.raises(ValidationError, match=r"mass_scale\.low must be > 0"):
        widened(make_task("spot_box_push").config, 6.0)
    with pytest.raises(ValueError, match="widen_ranges=0 must be in"):
        widened(make_task("spot_box_push").config, 0)


def _leaves(tree: dict, prefix: str = "") -> dict:
    """A nested config as {"a.b.low": value}, for comparing numbers within a tolerance."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out
