"""Every dataset, checkpoint and exported policy says what made it; train warns when the
dataset's physics is not the one it runs on."""

from __future__ import annotations

import json
import logging
import subprocess
from pathlib import Path

import pytest
import torch

from deploy.export import export_policy
from rl.config import TD3Config
from rl.dataset import load_manifest, save_manifest
from rl.provenance import CODE_VERSION_VARIABLE, PHYSICS, code_version, library_versions, physics_changes
from rl.run import TrainingRun, train

TINY = TD3Config(
    num_envs=4, batch_size=16, learning_starts=2, eval_interval=5, eval_episodes=2, checkpoint_interval=5,
    buffer_size=1000, actor_hidden=(32,), critic_hidden=(32,),
)  # fmt: skip


def test_the_running_libraries_are_named_and_a_changed_physics_version_is_reported() -> None:
    running = library_versions()
    assert running["mujoco"] and running["torch"] and set(PHYSICS) <= set(running)
    assert physics_changes(running) == [] and physics_changes({}) == []
    assert physics_changes({**running, "mujoco": "0.0.1"}) == [f"mujoco 0.0.1 -> {running['mujoco']}"]


def test_a_tree_without_git_names_its_commit_in_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(CODE_VERSION_VARIABLE, "stale")
    assert code_version() not in ("stale", "unknown")  # this checkout's own git wins

    def no_git(*args: object, **kwargs: object) -> None:  # a copied tree: git finds no repository
        raise subprocess.CalledProcessError(128, "git")

    monkeypatch.setattr("rl.provenance.subprocess.run", no_git)
    monkeypatch.setenv(CODE_VERSION_VARIABLE, "abc1234")
    assert code_version() == "abc1234"
    monkeypatch.setenv(CODE_VERSION_VARIABLE, "")
    assert code_version() == "unknown"


def test_dataset_checkpoint_and_export_carry_it_and_train_warns_on_other_physics(
    expert: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    manifest = load_manifest(expert)
    assert manifest.libraries == library_versions() and manifest.code_version
    older = tmp_path / "older"
    older.mkdir()
    for path in expert.iterdir():
        (older / path.name).symlink_to(path.resolve())
    (older / "manifest.json").unlink()
    save_manifest(older, manifest.model_copy(update={"libraries": {**manifest.libraries, "mujoco": "0.0.1"}}))
    run = tmp_path / "run"
    with caplog.at_level(logging.WARNING, logger="rl.run"):
        train("toy_push", {}, TINY, TrainingRun(run, 6, dataset=older, seed=3, progress=False))
    assert "mujoco 0.0.1 ->" in caplog.text
    recorded = torch.load(run / "checkpoint.pt", weights_only=False)["provenance"]
    assert recorded["seed"] == 3 and recorded["backend"] == "mujoco" and recorded["libraries"] == library_versions()
    run_file = json.loads((run / "run.json").read_text())
    assert run_file["dataset_provenance"]["libraries"]["mujoco"] == "0.0.1" and run_file["seed"] == 3
    exported = export_policy(run / "checkpoint.pt", "torchscript")
    metadata = json.loads(exported.with_name(exported.name + ".json").read_text())
    assert metadata["provenance"] == recorded
