"""Episode ranges other than a preset's: for evaluating beyond what a policy trained on.

A policy and its teacher are compared on the ranges a preset trains on and on wider
ones (every start and randomisation range 1.5x as wide about its centre, say). Two ways
to get them, both used by `smpc2rl eval` and `smpc2rl plan`: an override file holding
part of a task config, merged key by key over the preset's, and `widened`, which widens
every range of a config by one factor. Either result is validated by the task's config
model, so a range that leaves its allowed bounds is refused with the field's name.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from tasks.base import DeploymentRandomization, Range, TaskConfig

MAX_WIDEN_FACTOR = 10


def merged(base: dict, changes: dict) -> dict:
    """`base` with `changes` laid over it; nested objects (a range, the randomisation)
    are merged too, so an override names only what it changes."""
    out = dict(base)
    for key, value in changes.items():
        inner = out.get(key)
        out[key] = merged(inner, value) if isinstance(inner, dict) and isinstance(value, dict) else value
    return out


def widened(config: TaskConfig, factor: float) -> TaskConfig:
    """`config` with every `Range` in it (starts, goals, object randomisation) `factor`
    times as wide about its centre; 1 leaves it as it is."""
    if not 0 < factor <= MAX_WIDEN_FACTOR:
        raise ValueError(f"widen_ranges={factor} must be in (0, {MAX_WIDEN_FACTOR}]")
    return type(config).model_validate(_widen(config, factor))


def _widen(model: BaseModel, factor: float) -> dict[str, Any]:
    out = model.model_dump()
    for name, value in model:
        if isinstance(value, DeploymentRandomization):
            continue  # the robot's latency and noise, not where episodes start
        if isinstance(value, Range):
            centre, half = (value.low + value.high) / 2, (value.high - value.low) / 2 * factor
            out[name] = {"low": centre - half, "high": centre + half}
        elif isinstance(value, BaseModel):
            out[name] = _widen(value, factor)
    return out
