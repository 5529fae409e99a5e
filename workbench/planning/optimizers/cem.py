"""The cross-entropy method: the next warm start is the mean of each tile's best samples."""

from __future__ import annotations

from typing import Literal

import torch
from pydantic import Field

from tasks.strict import StrictModel
from workbench.planning.optimizers.base import Optimizer, finite_or_large


class CrossEntropyMethod(Optimizer):
    class Config(StrictModel):
        name: Literal["cem"] = "cem"
        elite_fraction: float = Field(default=0.1, gt=0, le=1, description="share of samples averaged")

    def __init__(self, config: Config) -> None:
        self.config = config

    def update(self, knots: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
        """Invalid rollouts rank last, so they are averaged only where fewer valid ones exist."""
        rows = torch.arange(knots.shape[0], device=knots.device)
        count = max(1, round(self.config.elite_fraction * costs.shape[1]))
        best = torch.topk(-finite_or_large(costs), count, dim=1).indices
        return knots[rows[:, None], best].mean(dim=1)


OPTIMIZER = CrossEntropyMethod
