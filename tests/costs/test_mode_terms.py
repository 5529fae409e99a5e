"""A cost model's mode terms are its own terms, so switching them off is a real weight edit."""

from __future__ import annotations

import pytest

from costs.registry import COST_MODELS


@pytest.mark.parametrize("task", sorted(COST_MODELS))
def test_the_mode_terms_are_terms_of_the_cost_model(task: str) -> None:
    model = COST_MODELS[task]
    assert set(model.mode_terms) <= set(model.term_names())
    defaults = model().model_dump()
    assert not model.mode_terms or any(defaults[term] > 0 for term in model.mode_terms)  # the default holds one mode
