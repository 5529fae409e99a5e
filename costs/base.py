"""Dense cost models: weights declared once, with bounds, turned into a runtime tensor.

A cost model is a pydantic model whose float fields are the term weights; each field's
bounds (ge/le) and description drive validation, the UI's sliders and the preset
files, so there is no second list of weights anywhere. `terms(env)` returns one
unweighted cost per term and world; the planner multiplies them by `weights_tensor`, a
tensor it owns and updates in place, so a slider edit reaches the next replan without
recompiling or recapturing anything.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import TYPE_CHECKING, ClassVar

import torch

from tasks.strict import StrictModel

if TYPE_CHECKING:
    from tasks.env import Env


class CostModel(StrictModel):
    task: ClassVar[str]
    # The terms that hold the planner to the task's one intended contact mode: with their
    # weights at 0 the same cost is free to mix modes (`smpc2rl ablate q4-multimodality`).
    mode_terms: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def term_names(cls) -> list[str]:
        return list(cls.model_fields)

    @classmethod
    def bounds(cls) -> dict[str, tuple[float, float, str]]:
        """term -> (lowest, highest, description), from the field metadata."""
        result = {}
        for name, field in cls.model_fields.items():
            low = high = None
            for constraint in field.metadata:
                low = getattr(constraint, "ge", low)
                high = getattr(constraint, "le", high)
            if low is None or high is None:
                raise TypeError(f"{cls.__name__}.{name} must declare ge= and le= bounds")
            result[name] = (float(low), float(high), field.description or "")
        return result

    def weights_tensor(self, device: torch.device) -> torch.Tensor:
        return torch.tensor([getattr(self, name) for name in self.term_names()], device=device)

    @abstractmethod
    def terms(self, env: Env) -> torch.Tensor:
        """(nworld, nterms) unweighted costs of the current step, columns in field order."""
