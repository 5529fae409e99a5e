"""The paper's central claim at CPU scale: on toy_push, sparse-reward TD3 with the SMPC
expert data mixed in learns the task within minutes, and the same budget without the
expert data does not; the learned policy then keeps working through export and the
sim-to-sim check (ONNX, the deployment runtime, state noise and a cycle of latency on
classic MuJoCo).

Both runs are the session's (tests/conftest.py): `toy_preset_run` (`smpc2rl run-preset
toy_push_cpu --budget small`), whose training curve must pass 90% within the first
STEPS env steps, and `toy_no_expert_run`, the same preset's TD3 for STEPS without the
expert data, which must stay below 10%. Settings are the `toy_push_cpu` preset's: the
paper's algorithm with budgets sized for two CPU cores (32 envs, batch 512, tau 0.1,
gamma 0.97; see docs/BENCHMARKS.md). Seen: with expert data 100% at 1,800 env steps;
without, 0% throughout; one run with expert data peaked at 81% by 2,000 steps, so STEPS
is 3,000.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.toy_run import NO_EXPERT_STEPS, Finished

STEPS = NO_EXPERT_STEPS


def _successes(run: Path, steps: int) -> list[float]:
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    return [record["success_rate"] for record in records if record["env_steps"] <= steps]


@pytest.mark.slow
def test_expert_data_makes_sparse_td3_learn_and_its_absence_does_not(
    toy_preset_run: Finished, toy_no_expert_run: Finished
) -> None:
    for run in (toy_preset_run, toy_no_expert_run):
        assert run.result.returncode == 0, run.result.stderr[-3000:]
    with_expert = _successes(toy_preset_run.out / "train", STEPS)
    without_expert = _successes(toy_no_expert_run.out, STEPS)
    print(f"success with expert data: {with_expert}\nwithout: {without_expert}")
    assert max(with_expert) >= 0.9
    assert max(without_expert) < 0.1
    check = json.loads((toy_preset_run.out / "report.json").read_text())["sim2sim"]
    print(f"sim2sim: {check}")
    assert check["success_rate"] >= 0.8 and check["safety_stops"] == 0
