"""Task name -> its dense cost model (one line per task, written out by hand)."""

from __future__ import annotations

from costs.base import CostModel
from costs.box_push import G1BoxPushCost, SpotBoxPushCost
from costs.spot_reach import SpotReachCost
from costs.tire import SpotTireRollCost, SpotTireUprightCost
from costs.toy_push import ToyPushCost

COST_MODELS: dict[str, type[CostModel]] = {
    model.task: model
    for model in (ToyPushCost, SpotReachCost, SpotBoxPushCost, SpotTireUprightCost, SpotTireRollCost, G1BoxPushCost)
}


def cost_model(task: str, weights: dict[str, float] | None = None) -> CostModel:
    try:
        model = COST_MODELS[task]
    except KeyError:
        raise ValueError(f"no cost model for task {task!r}; known: {', '.join(COST_MODELS)}") from None
    return model(**(weights or {}))
