"""Task name -> its dense cost model, found in the `costs` package.

A task's cost model is the module `costs/<task>.py` that assigns `COST_MODEL = <its
CostModel subclass>` (whose `task` is that name); the registry finds it by reading the
package on first use (`tasks.catalogue`), so adding a cost model edits no list.
"""

from __future__ import annotations

from collections.abc import Mapping

from costs.base import CostModel
from tasks.catalogue import Catalogue

COST_MODELS: Mapping[str, type[CostModel]] = Catalogue(
    "costs", "COST_MODEL", kind=CostModel, name_of=lambda model: model.task, what="cost model"
)


def cost_model(task: str, weights: dict[str, float] | None = None) -> CostModel:
    try:
        model = COST_MODELS[task]
    except KeyError:
        raise ValueError(f"no cost model for task {task!r}; known: {', '.join(COST_MODELS)}") from None
    return model(**(weights or {}))
