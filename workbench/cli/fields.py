"""Command-line flags generated from pydantic model fields.

A setting's type, default, help text (the field's `description`) and bounds (ge/gt/le/lt)
are declared once, on its model; the flag follows, and a value out of bounds stops at the
parser with the flag's name and its allowed range. A flag's old spellings stay as
deprecated aliases: they parse the same and print a one-line note to stderr.
"""

from __future__ import annotations

import argparse
import math
import sys
import types
from collections.abc import Callable, Sequence
from typing import Any, Literal, Union, get_args, get_origin

import annotated_types
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from tasks.strict import interval

FROM_MODEL: Any = object()  # the default of `add_field_flag`: the field's own


class DeprecatedAliases(argparse.Action):
    """Stores a flag's value whichever spelling gave it; an old spelling also says which
    one replaces it."""

    def __init__(self, option_strings: list[str], dest: str, deprecated: Sequence[str] = (), **kwargs: Any) -> None:
        super().__init__(option_strings, dest, **kwargs)
        self.deprecated = frozenset(deprecated)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        if option_string in self.deprecated:
            print(f"smpc2rl: {option_string} is deprecated; use {self.option_strings[0]}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_field_flag(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    model: type[BaseModel],
    name: str,
    *,
    flag: str | None = None,
    deprecated: Sequence[str] = (),
    default: Any = FROM_MODEL,
    help: str | None = None,
    shown_default: str | None = None,
    metavar: str | None = None,
    required: bool = False,
    many: bool = False,
    dest: str | None = None,
) -> argparse.Action:
    """Add `--<name with dashes>` for `model.<name>`. `default=None` makes it an override
    (None: keep what the preset or command already has); `many` takes a comma-separated
    list, every value within the field's bounds; `deprecated` lists old spellings;
    `shown_default` is what the help says the default is, where it is not `default`."""
    field = model.model_fields[name]
    if default is FROM_MODEL:
        default = None if field.is_required() else field.default
    kind = _scalar(field.annotation)
    names = get_args(kind) if get_origin(kind) is Literal else ()
    if not names and kind not in _NOUNS:
        raise TypeError(f"{model.__name__}.{name}: no command-line flag for a field of type {kind}")
    allowed = f"of {', '.join(names)}" if names and many else interval(field)
    text = "; ".join(part for part in (help or field.description, allowed) if part)
    if shown_default is None and default is not None and not required:
        shown_default = ",".join(map(str, default)) if many else str(default)
    if shown_default is not None:
        text = f"{text} (default: {shown_default})"
    if deprecated:
        text = f"{text}; {'/'.join(deprecated)}: the old spelling, deprecated"
    options: dict[str, Any] = {}
    if names and not many:
        options["choices"] = names
        convert: Callable[[str], Any] = str
    elif names:
        convert = _name_list(names)
    else:
        convert = _comma_list(kind, field) if many else _bounded(kind, field)
    return parser.add_argument(
        flag or "--" + name.replace("_", "-"),
        *deprecated,
        action=DeprecatedAliases,
        deprecated=deprecated,
        dest=dest or name,
        type=convert,
        default=default,
        required=required,
        help=text.replace("%", "%%"),
        metavar=metavar,
        **options,
    )


def _allowed_range(field: FieldInfo) -> str:
    """The field's bounds as a sentence: `must be >= 1`, `must lie in (0, 3600] seconds`."""
    bounds = interval(field)
    if not bounds:
        return ""
    return f"must lie in {bounds}" if bounds[0] in "[(" else f"must be {bounds}"


def _within(value: float, field: FieldInfo) -> bool:
    """NaN fails every comparison, so it is never within bounds."""
    checks = {
        annotated_types.Ge: lambda b: value >= b.ge,
        annotated_types.Gt: lambda b: value > b.gt,
        annotated_types.Le: lambda b: value <= b.le,
        annotated_types.Lt: lambda b: value < b.lt,
    }
    return all(checks[type(b)](b) for b in field.metadata if type(b) in checks)


def _bounded(kind: type, field: FieldInfo) -> Callable[[str], Any]:
    bounds = _allowed_range(field)

    def convert(text: str) -> Any:
        value = _parse(text, kind)
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text}: must be a finite number")
        if not _within(value, field):
            raise argparse.ArgumentTypeError(f"{text}: {bounds}")
        return value

    return convert


def _comma_list(kind: type, field: FieldInfo) -> Callable[[str], list]:
    bounds = _allowed_range(field)

    def convert(text: str) -> list:
        try:
            values = [kind(part) for part in text.split(",") if part]
        except ValueError:
            values = []
        if not values:
            raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of {_NOUNS[kind][1]}")
        if not all(_within(value, field) for value in values):
            raise argparse.ArgumentTypeError(f"{text!r}: every value {bounds}")
        return values

    return convert


def _name_list(allowed: tuple[str, ...]) -> Callable[[str], list[str]]:
    def convert(text: str) -> list[str]:
        names = text.split(",")
        for name in names:
            if name not in allowed:
                raise argparse.ArgumentTypeError(f"{name!r} is not one of {', '.join(allowed)}")
        return names

    return convert


_NOUNS = {int: ("an integer", "integers"), float: ("a number", "numbers"), str: ("text", "names")}


def _parse(text: str, kind: type) -> Any:
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {_NOUNS[kind][0]}") from None


def _scalar(annotation: Any) -> Any:
    """`int | None` -> int: an optional setting's flag takes the setting's type;
    `tuple[X, ...]` -> X: a list setting's flag (`many`) takes its items' type."""
    if get_origin(annotation) in (Union, types.UnionType):
        members = [a for a in get_args(annotation) if a is not type(None)]
        if len(members) == 1:
            return _scalar(members[0])
    if get_origin(annotation) is tuple and get_args(annotation)[1:] == (Ellipsis,):
        return get_args(annotation)[0]
    return annotation
