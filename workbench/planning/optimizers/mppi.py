"""Model-predictive path integral: the next warm start is the softmin-weighted mean of the samples."""

from __future__ import annotations

from typing import Literal

import torch
from pydantic import Field

from tasks.strict import StrictModel
from workbench.planning.optimizers.base import Optimizer, finite_or_large


class PathIntegral(Optimizer):
    class Config(StrictModel):
        name: Literal["mppi"] = "mppi"
        temperature: float = Field(default=0.1, gt=0, le=100, description="softmax temperature on cost")

    def __init__(self, config: Config) -> None:
        self.config = config

    def update(self, knots: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
        """Costs are shifted by each tile's best valid cost before the softmax (no underflow);
        invalid rollouts get weight zero."""
        finite = torch.isfinite(costs)
        shifted = costs - finite_or_large(costs).min(dim=1, keepdim=True).values
        weights = torch.softmax(-shifted / self.config.temperature, dim=1)
        weights = torch.where(finite, weights, torch.zeros_like(weights))
        weights = weights / weights.sum(dim=1, keepdim=True).clamp_min(1e-12)
        return torch.einsum("mk,mkcd->mcd", weights, knots)


OPTIMIZER = PathIntegral
