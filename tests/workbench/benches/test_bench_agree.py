"""`smpc2rl bench agree`: classic MuJoCo and MuJoCo Warp (here on the CPU device) agree.

Tolerances, over one second (50 control steps) from one start: every key point within
AGREE_M[sequence] of its twin, the contact mode the same in at least MODE_AGREEMENT of
the steps, and the SMPC's rollout costs from the shared start within COST_GAP of each
other. The engines' contact solvers differ in float order and iteration, so a push drifts
apart faster than free motion: the teacher's toy push, the most contact-rich sequence
here, measured 2.4 cm at 0.5 s and 6.2 cm at 1 s; random actions stay under 1 cm. A
broken contact or a model that loads differently shows up as decimetres.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from workbench.benches.agree import bench_agree
from workbench.planning.smpc import PlannerConfig

AGREE_M = {"random": 0.02, "teacher": 0.1}
MODE_AGREEMENT = 0.8
COST_GAP = 0.05


@pytest.mark.slow
@pytest.mark.parametrize("task", ["toy_push", "spot_reach"])
def test_both_engines_run_the_same_actions_alike(task: str, tmp_path: Path) -> None:
    out = tmp_path / "agree.jsonl"
    row = bench_agree(task, 50, seed=0, config=PlannerConfig(samples_per_tile=16, horizon_steps=20), out=str(out))
    assert json.loads(out.read_text()) == row and row["warp_device"]
    for sequence in ("random", "teacher"):
        result = row[sequence]
        assert result["steps"] == 50
        assert result["max_key_point_gap_m"] < AGREE_M[sequence], (sequence, result)
        assert result["contact_mode_agreement"] >= MODE_AGREEMENT, (sequence, result)
    assert row["first_plan"]["rollout_cost_max_relative_gap"] < COST_GAP
