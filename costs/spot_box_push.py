"""Dense cost of spot_box_push: the shared box-pushing cost (`costs.box_push`) at Spot's stand-off."""

from __future__ import annotations

from costs.box_push import BoxPushCost


class SpotBoxPushCost(BoxPushCost):
    task = "spot_box_push"
    standoff_m = 0.95


COST_MODEL = SpotBoxPushCost
