"""The base of every settings model: frozen, no unknown fields, finite numbers, no booleans as numbers.

Task configs, cost weights, planner and training settings all come from JSON a user
wrote (a preset, the UI, a CLI flag). Pydantic on its own reads `true` as 1, accepts
NaN and Infinity, and checks NaN against a bound (so a NaN weight is reported as "must
be <= 20"). Every such model inherits from `StrictModel` instead, so the rule is
declared once and holds at every boundary, nested models and tuples of numbers included.
"""

from __future__ import annotations

import typing
from typing import Annotated, Any

import annotated_types
from pydantic import BaseModel, ConfigDict, Tag, ValidationInfo, field_validator
from pydantic.fields import FieldInfo


def _mentions(annotation: Any, kind: Any) -> bool:
    """Whether `kind` appears anywhere in a (possibly generic or union) annotation."""
    if annotation is kind:
        return True
    return any(_mentions(argument, kind) for argument in typing.get_args(annotation))


def _bool_at(value: Any) -> list[str] | None:
    """Where a boolean sits in `value` (a path of keys and indices; [] for `value` itself)."""
    if isinstance(value, bool):
        return []
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list | tuple) else ()
    for key, item in items:
        inner = _bool_at(item)
        if inner is not None:
            return [str(key), *inner]
    return None


class StrictModel(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_for_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        """A field of numbers given true/false is an error, not 1/0 (fields typed bool or Any
        are left alone; an Any field is validated by the model it feeds)."""
        annotation = cls.model_fields[info.field_name].annotation
        numeric = _mentions(annotation, int) or _mentions(annotation, float)
        if not numeric or _mentions(annotation, bool) or _mentions(annotation, Any):
            return value
        where = _bool_at(value)
        if where is not None:
            raise ValueError(f"{'.'.join(where) + ': ' if where else ''}must be a number, not true or false")
        return value


def interval(field: FieldInfo) -> str:
    """A field's bounds as written once in its model: `[1, 65536]`, `(0, 3600] seconds`,
    `>= 1`; empty for an unbounded field. Every message that states an allowed range reads it
    from here, so the range in an error is the one the model enforces."""
    low = high = None
    for bound in field.metadata:
        if isinstance(bound, annotated_types.Ge):
            low = ("[", ">=", bound.ge)
        elif isinstance(bound, annotated_types.Gt):
            low = ("(", ">", bound.gt)
        elif isinstance(bound, annotated_types.Le):
            high = ("]", "<=", bound.le)
        elif isinstance(bound, annotated_types.Lt):
            high = (")", "<", bound.lt)
    if low and high:
        text = f"{low[0]}{low[2]}, {high[2]}{high[0]}"
    elif low or high:
        _, sign, value = low or high
        text = f"{sign} {value}"
    else:
        return ""
    extra = field.json_schema_extra if isinstance(field.json_schema_extra, dict) else {}
    return f"{text} {extra['unit']}" if "unit" in extra else text


def field_at(model: type[BaseModel], location: tuple[int | str, ...]) -> FieldInfo | None:
    """The field a pydantic error's `loc` points at, through nested models and into the
    chosen member of a tagged union; None where the path leaves models (a dict key, a list
    index)."""
    return _walk(model, location)[0]


def written_location(model: type[BaseModel], location: tuple[int | str, ...]) -> tuple[int | str, ...]:
    """A pydantic error's `loc` as the input spells it: without the tag pydantic inserts
    after a tagged union (`planner.optimizer.cem.elite_fraction` is the file's
    `planner.optimizer.elite_fraction`, the tag being the config's `name`)."""
    return _walk(model, location)[1]


def _walk(model: type[BaseModel], location: tuple[int | str, ...]) -> tuple[FieldInfo | None, tuple[int | str, ...]]:
    current: type[BaseModel] | None = model
    members: dict[str, type[BaseModel]] = {}
    field = None
    written: list[int | str] = []
    for key in location:
        if key in members:  # the tag of the member that was validated
            current, members = members[key], {}
            continue
        written.append(key)
        if current is None or not isinstance(key, str) or key not in current.model_fields:
            current = field = None
            continue
        field = current.model_fields[key]
        current, members = _model(field.annotation), _tagged_members(field.annotation)
    return field, tuple(written)


def _model(annotation: Any) -> type[BaseModel] | None:
    return annotation if isinstance(annotation, type) and issubclass(annotation, BaseModel) else None


def _tagged_members(annotation: Any) -> dict[str, type[BaseModel]]:
    """tag -> model of a union of `Annotated[Model, Tag(tag)]` members (a union told apart
    by a callable discriminator); empty for any other annotation."""
    members = {}
    for member in typing.get_args(annotation):
        if typing.get_origin(member) is Annotated:
            inner, *extras = typing.get_args(member)
            for extra in extras:
                if isinstance(extra, Tag) and _model(inner) is not None:
                    members[extra.tag] = inner
    return members
