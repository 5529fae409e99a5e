"""Residual norms for dense SMPC costs, batched over the leading dimension.

Each maps a residual (n, k) to a cost (n,). `smooth_abs` is the pseudo-Huber norm
sqrt(|r|^2 + p^2) - p: quadratic near zero, linear far away, so a distant goal does not
drown every other term.
"""

from __future__ import annotations

import torch


def quadratic(residual: torch.Tensor) -> torch.Tensor:
    return (residual**2).sum(dim=-1)


def l2(residual: torch.Tensor) -> torch.Tensor:
    return residual.norm(dim=-1)


def smooth_abs(residual: torch.Tensor, p: float = 0.1) -> torch.Tensor:
    return torch.sqrt((residual**2).sum(dim=-1) + p * p) - p


def barrier(value: torch.Tensor, limit: float) -> torch.Tensor:
    """Quadratic penalty on how far `value` (n,) exceeds `limit`, zero inside."""
    return torch.relu(value - limit) ** 2
