"""Exported policies compute what the torch actor computes, and say what they expect."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnxruntime
import pytest
import torch

from deploy.export import export_policy
from rl.config import TD3Config
from rl.run import load_actor
from rl.trainer import Trainer
from tasks.registry import make_task

TINY = {"num_envs": 4, "batch_size": 32, "buffer_size": 1000, "actor_hidden": (64, 64), "critic_hidden": (32,),
        "eval_interval": 5, "eval_episodes": 2, "learning_starts": 2, "checkpoint_interval": 5}  # fmt: skip


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    trainer = Trainer(make_task("toy_push"), TD3Config(**TINY), out, device="cpu")
    trainer.train(10, progress=False)  # trained a little, so the normaliser is not the identity
    return out / "checkpoint.pt"


@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_exported_policy_matches_the_torch_actor(checkpoint: Path, fmt: str) -> None:
    path = export_policy(checkpoint, fmt)
    actor, _ = load_actor(checkpoint)
    observations = torch.randn(256, actor.normalizer.mean.shape[0]) * 3
    with torch.no_grad():
        expected = actor(observations).numpy()
    if fmt == "onnx":
        session = onnxruntime.InferenceSession(str(path))
        actual = session.run(None, {"actor_obs": observations.numpy()})[0]
    else:
        actual = torch.jit.load(str(path))(observations).detach().numpy()
    assert np.abs(actual - expected).max() < 1e-5
    metadata = json.loads(path.with_name(path.name + ".json").read_text())
    assert metadata["task"] == "toy_push" and metadata["control_rate_hz"] == 50
    assert metadata["observation"]["size"] == actor.normalizer.mean.shape[0]
    assert metadata["action"]["command_limits"]["max_base_velocity"] == [1.0, 1.0]
    assert metadata["low_level_controller"].startswith("none")
    assert (metadata["onnx_opset"] == 17) == (fmt == "onnx")
