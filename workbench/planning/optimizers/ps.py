"""Predictive sampling, the paper's update rule: the next warm start is the elite itself."""

from __future__ import annotations

from typing import Literal

import torch

from tasks.strict import StrictModel
from workbench.planning.optimizers.base import Optimizer


class PredictiveSampling(Optimizer):
    class Config(StrictModel):
        name: Literal["ps"] = "ps"

    def __init__(self, config: Config) -> None:
        self.config = config

    def update(self, knots: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
        rows = torch.arange(knots.shape[0], device=knots.device)
        return knots[rows, torch.argmin(costs, dim=1)]


OPTIMIZER = PredictiveSampling
