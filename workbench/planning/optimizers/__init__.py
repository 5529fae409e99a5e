"""The planner's update rules, one module each, found by name.

Every module here that defines `OPTIMIZER` (a class with a pydantic `Config` whose `name`
is a one-value Literal, and an `update` method; see `base.Optimizer`) is an update rule;
adding one is adding its module. `OptimizerConfig` is the union of their configs, told
apart by `name`: what `PlannerConfig.optimizer` holds and a preset writes as
`"optimizer": {"name": "cem", "elite_fraction": 0.1}`.

Presets written before the configs were nested name the rule as a string beside flat
settings (`"optimizer": "cem", "cem_elite_fraction": 0.1, "mppi_temperature": 0.1`);
`nest_old_form` maps them.
"""

from __future__ import annotations

import importlib
import pkgutil
import typing
from typing import Annotated, Any

from pydantic import BaseModel, Discriminator, Tag

from workbench.planning.optimizers.base import Optimizer

DEFAULT_OPTIMIZER = "ps"  # predictive sampling, the paper's choice


def _discover() -> dict[str, type[Optimizer]]:
    """name -> class of every module of this package that defines OPTIMIZER."""
    found: dict[str, type[Optimizer]] = {}
    for module_info in pkgutil.iter_modules(__path__):
        module = importlib.import_module(f"{__name__}.{module_info.name}")
        optimizer = getattr(module, "OPTIMIZER", None)
        if optimizer is None:
            continue
        (name,) = typing.get_args(optimizer.Config.model_fields["name"].annotation)
        if name in found:
            raise TypeError(f"optimizer name {name!r} is taken by {found[name].__name__} and {optimizer.__name__}")
        found[name] = optimizer
    return found


OPTIMIZERS: dict[str, type[Optimizer]] = _discover()


def _tag(value: Any) -> str | None:
    """Which optimizer a config (a dict or a config) is for: its `name`."""
    return value.get("name") if isinstance(value, dict) else getattr(value, "name", None)


# A callable discriminator: StrictModel's before-validators rule out pydantic's field one.
OptimizerConfig = Annotated[
    typing.Union[tuple(Annotated[optimizer.Config, Tag(name)] for name, optimizer in OPTIMIZERS.items())],  # noqa: UP007
    Discriminator(_tag),
]


def make_optimizer(config: BaseModel) -> Optimizer:
    """The update rule `config` (one of OptimizerConfig) configures."""
    return OPTIMIZERS[config.name](config)


def _names() -> str:
    return ", ".join(OPTIMIZERS)


def _flat_keys(data: dict[str, Any]) -> dict[str, tuple[str, str]]:
    """The old flat settings in a planner section: key -> (optimizer name, setting)."""
    keys = {}
    for name, optimizer in OPTIMIZERS.items():
        for setting in optimizer.Config.model_fields:
            if setting != "name" and f"{name}_{setting}" in data:
                keys[f"{name}_{setting}"] = (name, setting)
    return keys


def nest_old_form(data: Any) -> Any:
    """A planner section (a dict) with its optimizer in the nested form.

    `"optimizer": "cem"` becomes `{"name": "cem"}`; flat `<name>_<setting>` keys move into
    the named optimizer's config, and those of other optimizers are dropped (they never
    had an effect). Flat keys beside a nested optimizer are refused, naming what to write."""
    if not isinstance(data, dict):
        return data
    chosen = data.get("optimizer", DEFAULT_OPTIMIZER)
    flat = _flat_keys(data)
    if isinstance(chosen, str):
        if chosen not in OPTIMIZERS:
            raise ValueError(f"planner.optimizer={chosen!r} must be one of {_names()}")
        settings = {setting: data[key] for key, (name, setting) in flat.items() if name == chosen}
        rest = {key: value for key, value in data.items() if key not in flat}
        return {**rest, "optimizer": {"name": chosen, **settings}}
    if flat:
        key, (name, setting) = next(iter(flat.items()))
        raise ValueError(
            f"planner.{key} is the old flat form, which only goes with a named optimizer "
            f'("optimizer": "{name}"); beside a nested optimizer write its settings inside it: '
            f'"optimizer": {{"name": "{name}", "{setting}": {data[key]!r}}}'
        )
    if not isinstance(chosen, dict | BaseModel):
        raise ValueError(
            f'planner.optimizer={chosen!r} must be a name (one of {_names()}) or {{"name": ..., its settings}}'
        )
    if isinstance(chosen, dict) and chosen.get("name") not in OPTIMIZERS:
        raise ValueError(f"planner.optimizer.name={chosen.get('name')!r} must be one of {_names()}")
    return data
