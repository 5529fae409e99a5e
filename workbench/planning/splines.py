"""Action sequences as splines: N_c control points interpolated over a T-step horizon.

The planner samples control points, not per-step actions, which keeps its rollouts
smooth (no high-frequency chatter for the low-level policy to track). Both maps are
fixed matrices, built once per (T, N_c): `interpolation` (T, N_c) turns knots into
actions (a natural cubic spline through knots at evenly spaced steps), and `fit`
(N_c, T) is its least-squares inverse, used to turn a time-shifted action sequence back
into knots for the warm start.
"""

from __future__ import annotations

import numpy as np
import torch


def knot_steps(horizon: int, control_points: int) -> np.ndarray:
    return np.linspace(0.0, horizon - 1, control_points)


def _natural_cubic(knots_t: np.ndarray, values: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Natural cubic spline through (knots_t, values) evaluated at `query` (1-D)."""
    n = knots_t.size
    if n == 2:
        return np.interp(query, knots_t, values)
    h = np.diff(knots_t)
    system = np.zeros((n, n))
    rhs = np.zeros(n)
    system[0, 0] = system[-1, -1] = 1.0  # natural ends: zero second derivative
    for i in range(1, n - 1):
        system[i, i - 1] = h[i - 1]
        system[i, i] = 2.0 * (h[i - 1] + h[i])
        system[i, i + 1] = h[i]
        rhs[i] = 6.0 * ((values[i + 1] - values[i]) / h[i] - (values[i] - values[i - 1]) / h[i - 1])
    second = np.linalg.solve(system, rhs)
    segment = np.clip(np.searchsorted(knots_t, query, side="right") - 1, 0, n - 2)
    t0, t1 = knots_t[segment], knots_t[segment + 1]
    width = t1 - t0
    a, b = (t1 - query) / width, (query - t0) / width
    return (
        a * values[segment]
        + b * values[segment + 1]
        + ((a**3 - a) * second[segment] + (b**3 - b) * second[segment + 1]) * width**2 / 6.0
    )


def interpolation_matrix(horizon: int, control_points: int) -> np.ndarray:
    """(T, N_c): actions = matrix @ knots, the spline being linear in its knot values."""
    knots_t = knot_steps(horizon, control_points)
    query = np.arange(horizon, dtype=float)
    basis = np.eye(control_points)
    return np.stack([_natural_cubic(knots_t, basis[i], query) for i in range(control_points)], axis=1)


class Spline:
    """Knots (..., N_c, d) <-> actions (..., T, d), and the warm-start time shift."""

    def __init__(self, horizon: int, control_points: int, device: torch.device) -> None:
        matrix = interpolation_matrix(horizon, control_points)
        self.horizon = horizon
        self.interpolation = torch.tensor(matrix, dtype=torch.float32, device=device)
        self.fit = torch.tensor(np.linalg.pinv(matrix), dtype=torch.float32, device=device)

    def actions(self, knots: torch.Tensor) -> torch.Tensor:
        return torch.einsum("tc,...cd->...td", self.interpolation, knots)

    def shifted_knots(self, knots: torch.Tensor, steps: int) -> torch.Tensor:
        """Knots of the same trajectory started `steps` later, holding its last action."""
        actions = self.actions(knots)
        index = torch.clamp(torch.arange(self.horizon, device=knots.device) + steps, max=self.horizon - 1)
        return torch.einsum("ct,...td->...cd", self.fit, actions[..., index, :])
