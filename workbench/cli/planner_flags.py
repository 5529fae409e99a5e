"""The planner's flags, shared by every command that plans (plan, bench plan, tune), and
the sample worlds' physics flags (plan, bench plan, tune, serve, collect).

Each planner flag overrides one `PlannerConfig` field of the preset's (or the defaults');
`--optimizer` picks an update rule and `--<rule>-<setting>` (`--cem-elite-fraction`) sets
one of its settings. Bounds and help are the fields'.
"""

from __future__ import annotations

import argparse

from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.planning.optimizers import OPTIMIZERS
from workbench.planning.smpc import PlannerConfig

# field -> (metavar, old spellings)
_PLANNER_FLAGS = {
    "samples_per_tile": ("K", ("--samples",)),
    "horizon_steps": ("T", ("--horizon",)),
    "execution_steps": ("N_e", ("--execute",)),
}


def _settings() -> dict[str, tuple[str, str]]:
    """`cem_elite_fraction` -> ("cem", "elite_fraction"): every optimizer setting's flag."""
    return {
        f"{name}_{setting}": (name, setting)
        for name, optimizer in OPTIMIZERS.items()
        for setting in optimizer.Config.model_fields
        if setting != "name"
    }


def add_planner_flags(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("planner (default: the preset's)")
    for name, (metavar, deprecated) in _PLANNER_FLAGS.items():
        shown = f"the preset's, else {PlannerConfig.model_fields[name].default}"
        add_field_flag(
            group, PlannerConfig, name, default=None, shown_default=shown, metavar=metavar, deprecated=deprecated
        )
    default_rule = PlannerConfig.model_fields["optimizer"].default.name
    group.add_argument(
        "--optimizer",
        choices=tuple(OPTIMIZERS),
        help=f"update rule (default: the preset's, else {default_rule}); its settings keep the preset's "
        "where it is the preset's rule, else the rule's defaults",
    )
    for dest, (name, setting) in _settings().items():
        field = OPTIMIZERS[name].Config.model_fields[setting]
        add_field_flag(
            group,
            OPTIMIZERS[name].Config,
            setting,
            flag="--" + dest.replace("_", "-"),
            dest=dest,
            default=None,
            shown_default=f"the preset's, else {field.default}",
            help=f"{name}: {field.description}",
        )


def planner_config(args: argparse.Namespace, base: PlannerConfig) -> PlannerConfig:
    """`base` with the planner flags given on the command line; validated as a whole (K x T)."""
    overrides = {name: getattr(args, name) for name in _PLANNER_FLAGS if getattr(args, name, None) is not None}
    rule = getattr(args, "optimizer", None) or base.optimizer.name
    optimizer = base.optimizer.model_dump() if rule == base.optimizer.name else {"name": rule}
    for dest, (name, setting) in _settings().items():
        value = getattr(args, dest, None)
        if value is None:
            continue
        if name != rule:
            flag = "--" + dest.replace("_", "-")
            raise ValueError(f"{flag} is a setting of the {name} optimizer, not of {rule}: add --optimizer {name}")
        optimizer[setting] = value
    return PlannerConfig(**{**base.model_dump(), **overrides, "optimizer": optimizer})


def add_rollout_flags(parser: argparse.ArgumentParser, *, iterations: bool = True) -> None:
    """Coarser sample worlds than the plant's: the planner's physics, never the plant's."""
    if iterations:
        add_field_flag(parser, Options, "rollout_iterations", metavar="N")
    add_field_flag(parser, Options, "rollout_substeps", metavar="N")
