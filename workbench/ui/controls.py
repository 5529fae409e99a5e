"""GUI widgets generated from pydantic models by reflection: one widget per field.

A cost model's weights and the planner's settings are declared once, with bounds and a
description; this module turns each field into a slider, number box or dropdown with
that range and hint, so adding a cost term adds its slider with no UI code.
"""

from __future__ import annotations

import typing
from collections.abc import Callable

import viser
from pydantic import BaseModel

Widget = viser.GuiInputHandle


def field_bounds(model: type[BaseModel], name: str) -> tuple[float | None, float | None]:
    """(lowest, highest) of a field from its ge/gt/le/lt constraints."""
    low = high = None
    for constraint in model.model_fields[name].metadata:
        low = getattr(constraint, "ge", getattr(constraint, "gt", low))
        high = getattr(constraint, "le", getattr(constraint, "lt", high))
    return low, high


def add_field_widgets(
    gui: viser.GuiApi,
    model: type[BaseModel],
    values: BaseModel,
    on_change: Callable[[str, object], None],
    fields: list[str] | None = None,
    caps: dict[str, float] | None = None,
) -> dict[str, Widget]:
    """One widget per field of `model`, set to `values`; edits call `on_change(name, value)`.

    Floats become sliders over their declared bounds, ints number boxes with those bounds,
    Literals dropdowns; each field's description is its hint. `caps` lowers a field's upper
    bound where the page offers less than the model allows."""
    widgets: dict[str, Widget] = {}
    for name in fields or list(model.model_fields):
        info = model.model_fields[name]
        value = getattr(values, name)
        hint = info.description or None
        low, high = field_bounds(model, name)
        if caps and name in caps:  # a cap only ever lowers the model's bound
            high = caps[name] if high is None else min(high, caps[name])
        if typing.get_origin(info.annotation) is typing.Literal:
            options = typing.get_args(info.annotation)
            widget = gui.add_dropdown(name, options=options, initial_value=value, hint=hint)
        elif info.annotation is int:
            widget = gui.add_number(name, initial_value=value, min=low, max=high, step=1, hint=hint)
        else:
            step = _step(low or 0.0, high)
            widget = gui.add_slider(name, min=low or 0.0, max=high, step=step, initial_value=value, hint=hint)
        widget.on_update(_forward(name, widget, on_change))
        widgets[name] = widget
    return widgets


def _forward(name: str, widget: Widget, on_change: Callable[[str, object], None]) -> Callable:
    def handler(_: object) -> None:
        on_change(name, widget.value)

    return handler


def _step(low: float, high: float) -> float:
    """A slider step near 1/200 of the range, rounded to 1, 2 or 5 times a power of ten."""
    span = max(high - low, 1e-9) / 200
    power = 10 ** int(f"{span:e}".split("e")[1])
    for factor in (1, 2, 5, 10):
        if factor * power >= span:
            return factor * power
    return 10 * power
