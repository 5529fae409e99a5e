"""The planner's flags, shared by every command that plans (plan, bench plan, tune), and
the sample worlds' flags, their physics and `--compile-step` (plan, bench plan, tune,
serve, collect, bench ui); `sim_spec`
builds the SimSpec of every command that simulates with a planner (also ablate, bench ui).

Each planner flag overrides one `PlannerConfig` field of the preset's (or the defaults');
`--optimizer` picks an update rule and `--<rule>-<setting>` (`--cem-elite-fraction`) sets
one of its settings. Bounds and help are the fields'.
"""

from __future__ import annotations

import argparse

from workbench.cli.fields import add_field_flag
from workbench.cli.options import Options
from workbench.planning.optimizers import OPTIMIZERS, flat_settings
from workbench.planning.sim_spec import SimSpec
from workbench.planning.smpc import PlannerConfig

# field -> (metavar, old spellings)
_PLANNER_FLAGS = {
    "samples_per_tile": ("K", ("--samples",)),
    "horizon_steps": ("T", ("--horizon",)),
    "execution_steps": ("N_e", ("--execute",)),
}


def add_planner_flags(parser: argparse.ArgumentParser, *, from_preset: bool, base: PlannerConfig | None = None) -> None:
    """`from_preset`: the command overrides a preset's planner (plan, tune), not `base`
    (default `PlannerConfig()`; bench plan), so the help's defaults are the preset's."""
    base = base or PlannerConfig()

    def shown(default: object) -> str:
        return f"the preset's, else {default}" if from_preset else str(default)

    group = parser.add_argument_group("planner (default: the preset's)" if from_preset else "planner")
    for name, (metavar, deprecated) in _PLANNER_FLAGS.items():
        add_field_flag(
            group,
            PlannerConfig,
            name,
            default=None,
            shown_default=shown(getattr(base, name)),
            metavar=metavar,
            deprecated=deprecated,
        )
    default_rule = PlannerConfig.model_fields["optimizer"].default.name
    settings = (
        "its settings keep the preset's where it is the preset's rule, else the rule's defaults"
        if from_preset
        else "its settings: the rule's defaults"
    )
    group.add_argument(
        "--optimizer", choices=tuple(OPTIMIZERS), help=f"update rule (default: {shown(default_rule)}); {settings}"
    )
    for dest, (name, setting) in flat_settings().items():
        field = OPTIMIZERS[name].Config.model_fields[setting]
        add_field_flag(
            group,
            OPTIMIZERS[name].Config,
            setting,
            flag="--" + dest.replace("_", "-"),
            dest=dest,
            default=None,
            shown_default=shown(field.default),
            help=f"{name}: {field.description}",
        )


def planner_config(args: argparse.Namespace, base: PlannerConfig) -> PlannerConfig:
    """`base` with the planner flags given on the command line; validated as a whole (K x T)."""
    overrides = {name: getattr(args, name) for name in _PLANNER_FLAGS if getattr(args, name, None) is not None}
    rule = getattr(args, "optimizer", None) or base.optimizer.name
    optimizer = base.optimizer.model_dump() if rule == base.optimizer.name else {"name": rule}
    for dest, (name, setting) in flat_settings().items():
        value = getattr(args, dest, None)
        if value is None:
            continue
        if name != rule:
            flag = "--" + dest.replace("_", "-")
            raise ValueError(f"{flag} is a setting of the {name} optimizer, not of {rule}: add --optimizer {name}")
        optimizer[setting] = value
    return PlannerConfig(**{**base.model_dump(), **overrides, "optimizer": optimizer})


def sim_spec(args: argparse.Namespace) -> SimSpec:
    """The simulators a command's flags ask for: `--backend` and the rollout flags it has
    (a command without one plans with the scene's own physics there)."""
    return SimSpec.of(
        args.backend,
        rollout_substeps=getattr(args, "rollout_substeps", None),
        rollout_solver_iterations=getattr(args, "rollout_iterations", None),
        rollout_integrator=getattr(args, "rollout_integrator", None),
        compile_step=getattr(args, "compile_step", False),
    )


def add_rollout_flags(parser: argparse.ArgumentParser, *, iterations: bool = True) -> None:
    """Coarser sample worlds than the plant's: the planner's physics, never the plant's."""
    if iterations:
        add_field_flag(parser, Options, "rollout_iterations", metavar="N")
    add_field_flag(parser, Options, "rollout_substeps", metavar="N")
    add_field_flag(parser, Options, "rollout_integrator")
    parser.add_argument(
        "--compile-step",
        action="store_true",
        help="mujoco: compile the planner's control step with torch.compile (needs a C++ compiler; "
        "the first replan waits for it, tens of seconds, seconds once cached); about twice as fast "
        "a replan at small K",
    )
