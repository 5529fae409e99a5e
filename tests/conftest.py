"""What every test shares: one learner thread, and one end-to-end run of the toy preset.

Torch runs one intra-op thread, as the CLI does (MuJoCo's thread pool owns the cores):
on a machine whose other core is busy, a second torch thread spins on a barrier for
every small op and slows training by orders of magnitude.

`toy_preset_run` is `smpc2rl run-preset toy_push_cpu --budget small`, run once per test
session: SMPC teacher episodes, expert collection, TD3 with the expert data, evaluation,
ONNX export, sim-to-sim and the report. The CLI's tests check the run and its resumes;
the learning test reads the same run's training curve.
"""

from __future__ import annotations

import pytest
import torch

from tests.toy_run import PresetRun, run_preset

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def toy_preset_run(tmp_path_factory: pytest.TempPathFactory) -> PresetRun:
    out = tmp_path_factory.mktemp("run_preset") / "toy"
    return PresetRun(out, run_preset(out))
