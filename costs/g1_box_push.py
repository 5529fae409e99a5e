"""Dense cost of g1_box_push: the shared box-pushing cost (`costs.box_push`) at G1's stand-off."""

from __future__ import annotations

from costs.box_push import BoxPushCost


class G1BoxPushCost(BoxPushCost):
    task = "g1_box_push"
    standoff_m = 0.55


COST_MODEL = G1BoxPushCost
