"""Old spellings of stored settings, rewritten once, as a file is read.

The settings models accept only today's form. What older presets and weight searches
wrote is translated here, before validation, with one warning per file naming the old
keys and what to write instead. Presets written before the optimizers' configs were
nested name the rule as a string beside flat settings (`"optimizer": "cem",
"cem_elite_fraction": 0.1, "mppi_temperature": 0.1`); today's form is
`"optimizer": {"name": "cem", "elite_fraction": 0.1}`. The content hash is computed from
the old flat form on purpose (`workbench.presets`), so a preset keeps its hash, and with
it its datasets and runs, whichever form its file is in.
"""

from __future__ import annotations

import json
import logging
from typing import Any

from pydantic import BaseModel

from workbench.planning.optimizers import DEFAULT_OPTIMIZER, OLD_FLAT_DEFAULTS, OPTIMIZERS, flat_settings

log = logging.getLogger(__name__)
_warned: set[str] = set()


def preset_in_todays_form(data: Any, source: str) -> Any:
    """A preset document (parsed JSON) with its planner in today's form; `source` (the
    file) is named in the warning and in any refusal."""
    if isinstance(data, dict) and isinstance(data.get("planner"), dict):
        return {**data, "planner": planner_in_todays_form(data["planner"], source)}
    return data


def planner_in_todays_form(planner: dict[str, Any], source: str) -> dict[str, Any]:
    """A planner section with its optimizer nested, warning (once per `source`) when it was not."""
    nested = nest_old_form(planner)
    old_keys = [key for key in planner if key not in nested or (key == "optimizer" and isinstance(planner[key], str))]
    if old_keys and source not in _warned:
        _warned.add(source)
        log.warning(
            '%s: planner.%s is the old form of the optimizer, read as "optimizer": %s; write that instead '
            "(the preset's content hash stays the same)",
            source,
            ", planner.".join(old_keys),
            json.dumps(nested["optimizer"]),
        )
    return nested


def nest_old_form(data: dict[str, Any]) -> dict[str, Any]:
    """A planner section with its optimizer in the nested form.

    `"optimizer": "cem"` becomes `{"name": "cem"}`; flat `<name>_<setting>` keys move into
    the named optimizer's config. Those of other optimizers never had an effect: they are
    dropped at their OLD_FLAT_DEFAULTS value and refused at any other, which the preset's
    content hash would lose. Flat keys beside a nested optimizer are refused, naming what
    to write."""
    chosen = data.get("optimizer", DEFAULT_OPTIMIZER)
    flat = {key: rule_setting for key, rule_setting in flat_settings().items() if key in data}
    if isinstance(chosen, str):
        if chosen not in OPTIMIZERS:
            raise ValueError(f"planner.optimizer={chosen!r} must be one of {', '.join(OPTIMIZERS)}")
        for key, (name, _) in flat.items():
            if name != chosen and (key not in OLD_FLAT_DEFAULTS or data[key] != OLD_FLAT_DEFAULTS[key]):
                raise ValueError(
                    f"planner.{key}={data[key]!r} is a setting of the {name} optimizer, which this planner "
                    f"does not use (planner.optimizer={chosen!r}), so it never had an effect: delete it. "
                    "The preset's content hash changes with it (the hash covered this value), so what was "
                    "made under the old hash (datasets, runs, searches) is not resumed"
                )
        settings = {setting: data[key] for key, (name, setting) in flat.items() if name == chosen}
        rest = {key: value for key, value in data.items() if key not in flat}
        return {**rest, "optimizer": {"name": chosen, **settings}}
    if not isinstance(chosen, dict | BaseModel):
        names = ", ".join(OPTIMIZERS)
        raise ValueError(f'planner.optimizer={chosen!r} must be a name (one of {names}) or {{"name": ..., settings}}')
    if flat:
        key, (name, setting) = next(iter(flat.items()))
        raise ValueError(
            f"planner.{key} is the old flat form, which only goes with a named optimizer "
            f'("optimizer": "{name}"); beside a nested optimizer write its settings inside it: '
            f'"optimizer": {{"name": "{name}", "{setting}": {data[key]!r}}}'
        )
    return data
