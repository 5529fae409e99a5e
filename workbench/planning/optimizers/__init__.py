"""The planner's update rules, one module each, found by name.

Every module here that assigns `OPTIMIZER` (a `base.Optimizer` subclass with a pydantic
`Config` whose `name` is a one-value Literal, the module's name) is an update rule; adding
one is adding its module. The package is read as a `tasks.catalogue.Catalogue`, but not
lazily: `OptimizerConfig`, the union of the rules' configs told apart by `name`, is a type
`PlannerConfig.optimizer` needs when it is defined, so every rule is imported with this
package. A preset writes it as `"optimizer": {"name": "cem", "elite_fraction": 0.1}`.

Presets written before the configs were nested name the rule as a string beside flat
settings (`"optimizer": "cem", "cem_elite_fraction": 0.1, "mppi_temperature": 0.1`);
`workbench.migration` rewrites them once, as they are read.
"""

from __future__ import annotations

import typing
from collections.abc import Mapping
from typing import Annotated, Any

from pydantic import BaseModel, Discriminator, Tag

from tasks.catalogue import Catalogue
from workbench.planning.optimizers.base import Optimizer

DEFAULT_OPTIMIZER = "ps"  # predictive sampling, the paper's choice

# Every old-form preset wrote these flat settings, at these values unless it set them: the
# planner's defaults when the settings were flat. A preset's content hash still covers them
# (`workbench.presets`), so a setting of a rule the preset does not use is accepted only at
# this value; any other value would be dropped and change the hash.
OLD_FLAT_DEFAULTS = {"cem_elite_fraction": 0.1, "mppi_temperature": 0.1}


def _config_name(optimizer: type[Optimizer]) -> str:
    """The one value of the `name` Literal of an update rule's Config."""
    (name,) = typing.get_args(optimizer.Config.model_fields["name"].annotation)
    return name


OPTIMIZERS: Mapping[str, type[Optimizer]] = Catalogue(
    __name__, "OPTIMIZER", kind=Optimizer, name_of=_config_name, what="optimizer"
)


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


def flat_settings() -> dict[str, tuple[str, str]]:
    """Every rule's setting in the old flat form, `<rule>_<setting>`: `cem_elite_fraction` ->
    ("cem", "elite_fraction"). Old presets, the content hash and the CLI's flags spell them so."""
    return {
        f"{name}_{setting}": (name, setting)
        for name, optimizer in OPTIMIZERS.items()
        for setting in optimizer.Config.model_fields
        if setting != "name"
    }
