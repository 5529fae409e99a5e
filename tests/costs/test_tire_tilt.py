"""The tire-upright cost's tilt term is linear in the ring's tilt angle."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from costs.registry import cost_model
from costs.tire import tilt_to_go
from workbench.presets import load_preset

PRESETS = Path(__file__).resolve().parents[2] / "presets"


def tilted(degrees: float, axis: int = 0) -> float:
    """tilt_to_go of a ring turned by `degrees` about world x (axis 0) or y (axis 1)."""
    half = math.radians(degrees) / 2
    quat = torch.tensor([[math.cos(half), 0.0, 0.0, 0.0]], dtype=torch.float64)
    quat[0, 1 + axis] = math.sin(half)
    return float(tilt_to_go(quat))


@pytest.mark.parametrize("degrees", [0.0, 1.0, 30.0, 45.0, 89.0, 90.0, 135.0, 180.0])
def test_tilt_to_go_falls_linearly_from_flat_to_upright(degrees: float) -> None:
    tilt_from_flat = min(degrees, 180.0 - degrees)  # a ring flipped over is flat again
    expected = 1.0 - tilt_from_flat / 90.0
    for axis in (0, 1):
        assert tilted(degrees, axis) == pytest.approx(expected, abs=1e-6)


def test_a_first_degree_of_lift_pays_as_much_as_any_other() -> None:
    assert tilted(0.0) - tilted(1.0) == pytest.approx(tilted(60.0) - tilted(61.0), rel=1e-3)


def test_tilt_is_on_by_default_and_the_no_tilt_preset_keeps_it_off() -> None:
    """The no-tilt preset is the baseline its rows in docs/BENCHMARKS.md were measured with:
    the weight has to stay off there now that the default has it on."""
    model = cost_model("spot_tire_upright")
    assert model.tilt == 40.0
    assert model.term_names()[:2] == ["flatness", "tilt"]
    assert load_preset(PRESETS / "spot_tire_upright_no_tilt.json").full_weights()["tilt"] == 0.0
    assert load_preset(PRESETS / "spot_tire_upright_default.json").full_weights()["tilt"] == 40.0
