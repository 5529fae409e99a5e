"""What every update rule is: a class with its own settings (`Config`) and one `update`.

Sampling, rollouts and the elite's commitment are the planner's (`workbench.planning.smpc`);
an update rule only decides where the next warm start goes. A rule lives in a module of
this package that names it `OPTIMIZER`; its `Config.name` is the module's name, by which
the package finds it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import torch

from tasks.strict import StrictModel

# Stands in for an invalid rollout's infinite cost where a rule must rank or shift costs.
LARGE_COST = 1e30


class Optimizer(ABC):
    """A base class rather than a protocol, so the package's catalogue can check that what
    a module names `OPTIMIZER` is an update rule."""

    Config: ClassVar[type[StrictModel]]

    @abstractmethod
    def update(self, knots: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
        """The next mean knots (M, N_c, d) from every tile's samples (M, K, N_c, d) and their
        costs (M, K), where an infinite cost marks an invalid rollout."""


def finite_or_large(costs: torch.Tensor) -> torch.Tensor:
    """`costs` with invalid (infinite) rollouts at LARGE_COST: ranked last, never a NaN."""
    return torch.where(torch.isfinite(costs), costs, torch.full_like(costs, LARGE_COST))
