"""The paper's central claim at CPU scale: on toy_push, sparse-reward TD3 with the SMPC
expert data mixed in learns the task within minutes, and the same budget without the
expert data does not. One test asserts both (issue 6, item 5), then sends the learned
policy through export and the sim-to-sim check (issue 8): ONNX, the deployment runtime,
state noise and a cycle of latency on classic MuJoCo.

Settings are the `toy_push_cpu` preset's: the paper's algorithm with budgets sized for
two CPU cores (32 envs, batch 512, tau 0.1, gamma 0.97; see docs/BENCHMARKS.md).
Seen: with expert data 100% at 1,800 env steps (115 s); without, 0% throughout. Once
(session 14, CI) the expert run peaked at 81% by 2,000 steps, so the budget is 3,000.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from deploy.export import export_policy
from deploy.sim2sim import Disturbances, sim2sim
from rl.run import train
from workbench.collect import CollectSettings, collect
from workbench.presets import load_preset

PRESET = Path(__file__).parents[2] / "presets" / "toy_push_cpu.json"
STEPS = 3000


def _successes(run: Path) -> list[float]:
    return [json.loads(line)["success_rate"] for line in (run / "metrics.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_expert_data_makes_sparse_td3_learn_and_its_absence_does_not(tmp_path: Path) -> None:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the CLI runs: MuJoCo's pool owns the cores
    try:
        preset = load_preset(PRESET)
        dataset = tmp_path / "expert"
        manifest = collect(preset, CollectSettings(samples=6000, tiles=16, shard_samples=2000, progress=False), dataset)
        assert manifest.statistics.success_rate >= 0.9
        train(preset, dataset, tmp_path / "with_expert", STEPS)
        train(preset, None, tmp_path / "without_expert", STEPS)
    finally:
        torch.set_num_threads(threads)
    with_expert = _successes(tmp_path / "with_expert")
    without_expert = _successes(tmp_path / "without_expert")
    print(f"success with expert data: {with_expert}\nwithout: {without_expert}")
    assert max(with_expert) >= 0.9
    assert max(without_expert) < 0.1
    policy = export_policy(tmp_path / "with_expert" / "checkpoint.pt", "onnx")
    check = sim2sim(policy, episodes=50, disturbances=Disturbances())
    print(f"sim2sim: {check}")
    assert check["success_rate"] >= 0.8 and check["safety_stops"] == 0
