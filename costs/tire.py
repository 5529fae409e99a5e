"""The tire ring's tilt measure (`costs/spot_tire_upright.py` weighs it), in a module of its
own so tests and probes evaluate it without building a cost model."""

from __future__ import annotations

import math

import torch

from tasks.geometry import z_axis_up


def tilt_to_go(quat: torch.Tensor) -> torch.Tensor:
    """1 - the ring's tilt / 90 deg: 1 flat, 0 upright. Linear in the angle, so the first
    degree of a lift already pays; `exp|z|` (flatness) is flat to second order there, and
    a planner that never lifts far sees no difference between its samples."""
    return 1.0 - torch.acos(z_axis_up(quat).abs().clamp(max=1.0)) / (math.pi / 2)
