"""The planner's update rules: found by name, each with its own settings; what each picks on
a tiny known cost; the old preset forms (a plain name, flat settings) still load, and a
bad name or setting says what is allowed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from pydantic import ValidationError

from workbench.migration import planner_in_todays_form
from workbench.planning.optimizers import OPTIMIZERS
from workbench.planning.smpc import PlannerConfig
from workbench.presets import InvalidPreset, Preset, load_preset

# Two tiles of four samples, one knot of one action each: sample k's knot is k. Tile 0's
# costs rise with k; in tile 1 sample 2 is the cheapest and sample 3 is invalid.
KNOTS = torch.arange(4, dtype=torch.float32).reshape(1, 4, 1, 1).repeat(2, 1, 1, 1)
COSTS = torch.tensor([[0.0, 1.0, 2.0, 3.0], [5.0, 1.0, 0.0, float("inf")]])


def _update(name: str, **settings: object) -> torch.Tensor:
    optimizer = OPTIMIZERS[name](OPTIMIZERS[name].Config(**settings))
    return optimizer.update(KNOTS, COSTS)[:, 0, 0]


def test_the_registry_finds_every_update_rule_by_its_config_name() -> None:
    assert set(OPTIMIZERS) == {"ps", "cem", "mppi"}
    for name, optimizer in OPTIMIZERS.items():
        assert optimizer.Config().name == name
    with pytest.raises(KeyError, match=r"no optimizer 'adam'; known: cem, mppi, ps"):
        OPTIMIZERS["adam"]


def test_predictive_sampling_takes_each_tiles_cheapest_sample() -> None:
    torch.testing.assert_close(_update("ps"), torch.tensor([0.0, 2.0]))


def test_cem_averages_the_cheapest_share_and_ranks_invalid_rollouts_last() -> None:
    torch.testing.assert_close(_update("cem", elite_fraction=0.5), torch.tensor([0.5, 1.5]))  # 2 of 4
    torch.testing.assert_close(_update("cem", elite_fraction=0.1), torch.tensor([0.0, 2.0]))  # at least one
    torch.testing.assert_close(_update("cem", elite_fraction=0.75), torch.tensor([1.0, 1.0]))  # {0,1,2}, {2,1,0}


def test_mppi_weights_by_softmin_of_cost_and_ignores_invalid_rollouts() -> None:
    cold = _update("mppi", temperature=0.01)  # nearly the cheapest sample
    torch.testing.assert_close(cold, torch.tensor([0.0, 2.0]), atol=1e-6, rtol=0)
    hot = _update("mppi", temperature=100.0)  # nearly the mean of the valid samples
    torch.testing.assert_close(hot, torch.tensor([1.5, 1.0]), atol=0.02, rtol=0)
    weights = torch.softmax(-torch.tensor([5.0, 1.0, 0.0]), dim=0)  # tile 1 at temperature 1
    expected = float(weights @ torch.tensor([0.0, 1.0, 2.0]))
    assert float(_update("mppi", temperature=1.0)[1]) == pytest.approx(expected, rel=1e-6)


def test_the_planner_defaults_to_predictive_sampling() -> None:
    assert PlannerConfig().optimizer == OPTIMIZERS["ps"].Config()
    assert PlannerConfig().model_dump()["optimizer"] == {"name": "ps"}


def test_the_nested_form_is_what_a_preset_writes_and_reads() -> None:
    config = PlannerConfig(optimizer={"name": "cem", "elite_fraction": 0.2})
    assert config.optimizer == OPTIMIZERS["cem"].Config(elite_fraction=0.2)
    assert json.loads(config.model_dump_json())["optimizer"] == {"name": "cem", "elite_fraction": 0.2}
    assert PlannerConfig.model_validate_json(config.model_dump_json()) == config


def test_the_model_takes_only_the_nested_form_and_says_what_to_write() -> None:
    with pytest.raises(ValidationError, match=r"planner.optimizer='mppi' must be \{\"name\": one of cem, mppi, ps"):
        PlannerConfig(optimizer="mppi")
    with pytest.raises(ValidationError, match="cem_elite_fraction"):
        PlannerConfig(cem_elite_fraction=0.2)
    assert planner_in_todays_form({"optimizer": "mppi"}, "a file") == {"optimizer": {"name": "mppi"}}


@pytest.mark.parametrize(
    ("old", "nested"),
    [
        ({"optimizer": "ps", "cem_elite_fraction": 0.1, "mppi_temperature": 0.1}, {"name": "ps"}),
        (
            {"optimizer": "cem", "cem_elite_fraction": 0.3, "mppi_temperature": 0.1},
            {"name": "cem", "elite_fraction": 0.3},
        ),
        (
            {"optimizer": "mppi", "cem_elite_fraction": 0.1, "mppi_temperature": 2.0},
            {"name": "mppi", "temperature": 2.0},
        ),
        ({"cem_elite_fraction": 0.1}, {"name": "ps"}),  # the old default rule; CEM's setting had no effect
    ],
)
def test_old_flat_settings_map_into_the_nested_form(old: dict, nested: dict) -> None:
    assert PlannerConfig(**planner_in_todays_form(old, "old.json")) == PlannerConfig(optimizer=nested)


SPOT_REACH_CPU = json.loads((Path(__file__).resolve().parents[3] / "presets" / "spot_reach_cpu.json").read_text())


def _old_file(tmp_path: Path, planner: dict) -> Path:
    """spot_reach_cpu.json (flat settings at their old defaults) with `planner` on top."""
    path = tmp_path / "old.json"
    flat = {"optimizer": "ps", "cem_elite_fraction": 0.1, "mppi_temperature": 0.1}  # as old files wrote them
    path.write_text(json.dumps({**SPOT_REACH_CPU, "planner": {**SPOT_REACH_CPU["planner"], **flat, **planner}}))
    return path


@pytest.mark.parametrize(
    ("planner", "flat_hash"),
    [
        ({"optimizer": "ps", "cem_elite_fraction": 0.1}, "7fa711e311d4e94b"),
        ({"optimizer": "mppi", "cem_elite_fraction": 0.1}, "459ae7f7aa1a940f"),
        ({"optimizer": "mppi", "mppi_temperature": 2.0}, "afa46dda605ca04d"),
        ({"optimizer": "cem", "cem_elite_fraction": 0.3}, "7b63123a1bc6da9a"),
    ],
)
def test_an_old_flat_preset_keeps_the_hash_it_had_when_the_settings_were_flat(
    tmp_path: Path, planner: dict, flat_hash: str
) -> None:
    assert load_preset(_old_file(tmp_path, planner)).content_hash == flat_hash


@pytest.mark.parametrize("rule", ["ps", "mppi"])
def test_a_setting_of_an_unused_rule_off_its_old_default_is_refused_saying_the_hash_changes(
    tmp_path: Path, rule: str
) -> None:
    """Such a file hashed 1fe0096a4df9cbd3 (ps) or 69f4c91761bc3d17 (mppi) when the settings
    were flat; dropping the value that never had an effect would change that silently."""
    with pytest.raises(
        InvalidPreset,
        match=rf"planner.cem_elite_fraction=0.3 is a setting of the cem optimizer, which this planner does not use "
        rf"\(planner.optimizer='{rule}'\), so it never had an effect: delete it. The preset's content hash changes",
    ):
        load_preset(_old_file(tmp_path, {"optimizer": rule, "cem_elite_fraction": 0.3}))


def _preset(planner: dict) -> Preset:
    return Preset.model_validate_json(json.dumps({"name": "p", "task": "toy_push", "planner": planner}))


def test_an_old_file_is_read_with_one_warning_naming_its_old_keys(tmp_path: Path, caplog) -> None:
    path = _old_file(tmp_path, {"optimizer": "mppi", "mppi_temperature": 2.0})
    with caplog.at_level("WARNING", logger="workbench.migration"):
        load_preset(path), load_preset(path)
    (line,) = [record.getMessage() for record in caplog.records]
    assert str(path) in line and "planner.optimizer, planner.cem_elite_fraction, planner.mppi_temperature" in line
    assert '"optimizer": {"name": "mppi", "temperature": 2.0}' in line


def test_an_old_preset_loads_and_keeps_its_content_hash(tmp_path) -> None:
    old = {"optimizer": "cem", "cem_elite_fraction": 0.3, "mppi_temperature": 0.1}
    path = tmp_path / "old.json"
    path.write_text(json.dumps({"name": "old", "task": "toy_push", "planner": old}))
    preset = load_preset(path)
    assert preset.planner.optimizer == OPTIMIZERS["cem"].Config(elite_fraction=0.3)
    assert preset.content_hash == _preset({"optimizer": {"name": "cem", "elite_fraction": 0.3}}).content_hash
    # The hash is of the flat form presets were first hashed in: shipped presets keep theirs.
    assert load_preset("toy_push_cpu").content_hash == "344bc08561435b0d"


def test_a_bad_optimizer_name_lists_the_allowed_ones(tmp_path: Path) -> None:
    with pytest.raises(InvalidPreset, match=r"planner.optimizer='adam' must be one of cem, mppi, ps"):
        load_preset(_old_file(tmp_path, {"optimizer": "adam"}))
    with pytest.raises(ValidationError, match=r"planner.optimizer.name='adam' must be one of cem, mppi, ps"):
        PlannerConfig(optimizer={"name": "adam"})
    with pytest.raises(InvalidPreset, match=r"must be a name \(one of cem, mppi, ps\)"):
        load_preset(_old_file(tmp_path, {"optimizer": 3}))


def test_a_bad_optimizer_setting_names_the_field_and_its_bound(tmp_path) -> None:
    path = tmp_path / "bad.json"
    path.write_text(
        json.dumps({"name": "bad", "task": "toy_push", "planner": {"optimizer": {"name": "cem", "elite_fraction": 2}}})
    )
    with pytest.raises(
        InvalidPreset,
        match=r"planner.optimizer.elite_fraction: Input should be less than or equal to 1 \(allowed: \(0, 1\]\)",
    ):
        load_preset(path)
    with pytest.raises(ValidationError, match=r"optimizer.mppi.temperature[\s\S]*greater than 0"):
        PlannerConfig(optimizer={"name": "mppi", "temperature": 0})
    with pytest.raises(ValidationError, match=r"optimizer.ps.temperature[\s\S]*Extra inputs are not permitted"):
        PlannerConfig(optimizer={"name": "ps", "temperature": 1.0})
    with pytest.raises(InvalidPreset, match=r"planner.optimizer.elite_fraction: .*less than or equal to 1"):
        load_preset(_old_file(tmp_path, {"optimizer": "cem", "cem_elite_fraction": 1.5}))  # the old form, the same


def test_flat_settings_beside_a_nested_optimizer_say_what_to_write() -> None:
    with pytest.raises(
        ValueError,
        match=r'planner.cem_elite_fraction is the old flat form.*"optimizer": \{"name": "cem", "elite_fraction": 0.2\}',
    ):
        planner_in_todays_form({"optimizer": {"name": "cem"}, "cem_elite_fraction": 0.2}, "a file")
