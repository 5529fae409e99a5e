"""Cost presets: a task, its cost weights and planner settings, frozen as content-hashed JSON.

A preset is data (`presets/<name>.json`), validated on load by the same models that
drive the planner and the UI: an unknown task, a weight outside its bounds or N_e > T
is an error naming the field. The hash covers the canonical JSON of everything but the
name, so two presets with the same content share it, and every downstream artefact
(dataset, checkpoint, report) records which preset produced it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import BaseModel, Field, ValidationError, model_validator

from costs.registry import COST_MODELS, cost_model
from rl.config import TD3Config
from rl.dataset import ContactFilter
from tasks.files import FileRefused, read_document, write_atomic
from tasks.registry import TASKS, make_task
from tasks.strict import StrictModel, field_at, interval, written_location
from workbench.migration import preset_in_todays_form
from workbench.planning.optimizers import OLD_FLAT_DEFAULTS, flat_settings
from workbench.planning.smpc import PlannerConfig


class InvalidPreset(ValueError):
    """A preset file that does not validate; the message names the file and the field."""


class Thresholds(StrictModel):
    """Acceptance thresholds a headless run of the preset must meet (all optional)."""

    teacher_success: float | None = Field(default=None, ge=0, le=1)
    policy_success: float | None = Field(default=None, ge=0, le=1)
    policy_time_ratio: float | None = Field(default=None, gt=0, description="policy time / teacher time, at most")


class Preset(StrictModel):
    name: str = Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.-]+$")
    task: str
    task_config: dict[str, Any] = Field(default_factory=dict, description="overrides of the task's config")
    weights: dict[str, float] = Field(
        default_factory=dict, description="every cost weight; omitted ones are filled with the defaults on load"
    )
    planner: PlannerConfig = PlannerConfig()
    training: dict[str, Any] = Field(default_factory=dict, description="overrides of the TD3 settings (rl.TD3Config)")
    thresholds: Thresholds = Thresholds()
    contact_filter: ContactFilter | None = Field(
        default=None, description="collect only episodes of these contact modes (`collect --contact-mode`)"
    )
    metadata: dict[str, Any] = Field(
        default_factory=dict,
        description="where the preset came from (a weight search's scores and settings); not in the content hash",
    )

    @model_validator(mode="before")
    @classmethod
    def _complete_weights(cls, data: Any) -> Any:
        """Store every weight, so a preset keeps its meaning if a default changes later."""
        if isinstance(data, dict) and data.get("task") in COST_MODELS:
            defaults = COST_MODELS[data["task"]]().model_dump()
            data = {**data, "weights": {**defaults, **(data.get("weights") or {})}}
        return data

    @model_validator(mode="after")
    def _known(self) -> Preset:
        if self.task not in TASKS:
            raise ValueError(f"task={self.task!r} must be one of {', '.join(TASKS)}")
        terms = COST_MODELS[self.task].term_names()
        unknown = set(self.weights) - set(terms)
        if unknown:
            raise ValueError(
                f"weights {sorted(unknown)} are not terms of {self.task}'s cost model; its terms: {', '.join(terms)}"
            )
        _within("weights", lambda: cost_model(self.task, self.weights), COST_MODELS[self.task])  # bounds
        _within("task_config", lambda: make_task(self.task, self.task_config))
        _within("training", lambda: TD3Config(**self.training), TD3Config)
        return self

    @property
    def content_hash(self) -> str:
        """Of what the preset does: its provenance (metadata) is left out, so a preset
        keeps its hash when metadata is added and old presets keep theirs."""
        content = self.model_dump(mode="json", exclude={"name", "metadata"})
        if content["contact_filter"] is None:
            del content["contact_filter"]  # presets from before the filter keep their hash
        content["planner"] = _flat_optimizer(content["planner"])
        canonical = json.dumps(content, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode()).hexdigest()[:16]

    def full_weights(self) -> dict[str, float]:
        return cost_model(self.task, self.weights).model_dump()


def _flat_optimizer(planner: dict[str, Any]) -> dict[str, Any]:
    """A planner section's dump with its optimizer in the flat form the hash covers.

    Presets were first hashed with the optimizer flat: its name beside every rule's settings
    (OLD_FLAT_DEFAULTS). The hash keeps that form (the chosen rule's settings as
    `<rule>_<setting>`, the old defaults for the others', which only those values could
    have), so a preset keeps the hash it had before optimizers became nested configs, and
    with it its datasets, runs and the hashes documents cite. A rule added later only adds
    keys to the presets that choose it."""
    settings = planner["optimizer"]
    name = settings["name"]
    flat = {key: settings[setting] for key, (rule, setting) in flat_settings().items() if rule == name}
    return {**planner, "optimizer": name, **OLD_FLAT_DEFAULTS, **flat}


def _within(field: str, build: Callable[[], object], model: type[BaseModel] | None = None) -> None:
    """Validate a part of the preset with its own model, naming its fields from the preset's root."""
    try:
        build()
    except ValidationError as error:
        raise ValueError(describe_errors(error, field, prefix=f"{field}.", model=model)) from None


BOUND_ERRORS = ("greater_than", "greater_than_equal", "less_than", "less_than_equal")


def describe_errors(
    error: ValidationError, subject: str = "value", prefix: str = "", model: type[BaseModel] | None = None
) -> str:
    """A pydantic error as one line: `field.path: message; ...` (the field named first).

    A validator's own message already names its fields, so it is shown without pydantic's
    "Value error, " and without a subject. Pydantic names only the bound that was broken;
    given the `model` that was validated, a bound error also states the field's whole range,
    and a path through a tagged union (the optimizer) is the input's, without the tag."""
    parts = []
    for entry in error.errors():
        message = entry["msg"].removeprefix("Value error, ")
        location = ".".join(map(str, written_location(model, entry["loc"]) if model is not None else entry["loc"]))
        field = field_at(model, entry["loc"]) if model is not None and entry["type"] in BOUND_ERRORS else None
        allowed = interval(field) if field is not None else ""
        if allowed:
            message = f"{message} (allowed: {allowed})"
        if location:
            parts.append(f"{prefix}{location}: {message}")
        elif entry["type"] == "value_error":
            parts.append(message)
        else:
            parts.append(f"{subject}: {message}")
    return "; ".join(parts)


def shipped_presets_folder() -> Path:
    """The presets installed with the package: the repository's `presets/`, package data."""
    return Path(str(resources.files("presets")))


def find_preset(reference: str | Path) -> Path:
    """A preset file by path, or a shipped preset by name from any working directory.

    `toy_push_cpu`, `toy_push_cpu.json` and `presets/toy_push_cpu.json` all name the shipped
    file unless that path exists where the command runs: a file that exists always wins."""
    path = Path(reference)
    if path.exists() or path.parent not in (Path("."), Path("presets")):
        return path
    folder = shipped_presets_folder()
    shipped = folder / (path.name if path.suffix == ".json" else f"{path.name}.json")
    if shipped.is_file():
        return shipped
    names = ", ".join(sorted(file.stem for file in folder.glob("*.json")))
    raise InvalidPreset(f"preset {reference} is neither a file nor a shipped preset; shipped: {names}")


def load_preset(path: str | Path) -> Preset:
    """The preset at `path`; any reason it cannot be read is an `InvalidPreset` naming the file."""
    path = find_preset(path)
    try:
        text = read_document(path)
    except FileNotFoundError:
        raise InvalidPreset(f"preset {path} does not exist") from None
    except FileRefused as error:
        raise InvalidPreset(f"preset {error}") from None
    except UnicodeDecodeError as error:
        raise InvalidPreset(f"preset {path} is not UTF-8 text (byte {error.start}): not a preset file") from None
    except OSError as error:
        raise InvalidPreset(f"preset {path} cannot be read: {error.strerror}") from None
    try:
        document = preset_in_todays_form(json.loads(text), str(path))
    except ValueError as error:  # not JSON, or an old form that cannot be read as today's
        raise InvalidPreset(f"preset {path} is invalid: {error}") from None
    try:
        return Preset.model_validate(document)
    except ValidationError as error:
        raise InvalidPreset(f"preset {path} is invalid: {describe_errors(error, 'preset', model=Preset)}") from None


def save_preset(preset: Preset, folder: Path) -> Path:
    """Write `<name>.json`; refuses to overwrite a preset with different content."""
    path = folder / f"{preset.name}.json"
    if path.exists():
        existing = load_preset(path)
        if existing.content_hash != preset.content_hash:
            raise InvalidPreset(f"preset {path} exists with other content; presets are immutable, pick a new name")
        return path
    write_atomic(path, preset.model_dump_json(indent=2) + "\n")
    return path
