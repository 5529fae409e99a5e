"""`smpc2rl export-policy CHECKPOINT --to onnx|torchscript`: the actor for deployment.

The exported graph is the actor with its observation normalisation inside (raw actor
observation in, delta action in [-1, 1] out, clamped there: an exported tanh can round
one float32 step past 1), so a robot-side runtime needs no Python from this project. A
JSON metadata file beside it says what the graph expects and drives: task, observation
size and the normaliser's statistics, clip and epsilon, action limits, control rate, the
frozen low-level controller it sits on, and which preset and run made it (the run as a
path relative to the exported file, so the metadata names nothing of this machine).
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import torch

from rl.networks import NORMALIZER_EPSILON, Actor
from rl.run import load_actor
from tasks.base import Task
from tasks.files import read_document, replace_atomic, write_atomic
from tasks.registry import make_task
from tasks.robots.base import CONTROL_RATE_HZ

ONNX_OPSET = 17


class _Deployed(torch.nn.Module):
    """The actor with its output clamped to [-1, 1] exactly, whatever the runtime's tanh."""

    def __init__(self, actor: Actor) -> None:
        super().__init__()
        self.actor = actor

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.actor(observation).clamp(-1.0, 1.0)


def policy_metadata(checkpoint: Path, state: dict, fmt: str, out: Path, clip: float) -> dict:
    task = make_task(state["task"], state["task_config"])
    actor_state = state["actor"]
    run_file = checkpoint.parent / "run.json"
    run = json.loads(read_document(run_file)) if run_file.exists() else {}
    return {
        "format": fmt,
        "onnx_opset": ONNX_OPSET if fmt == "onnx" else None,
        "task": task.name,
        "task_config": state["task_config"],
        "observation": {
            "name": "actor_obs",
            "size": int(actor_state["normalizer.mean"].shape[0]),
            "layout": _observation_layout(task),
            "normalizer_mean": actor_state["normalizer.mean"].tolist(),
            "normalizer_var": actor_state["normalizer.var"].tolist(),
            "normalizer": "clamp((obs - mean) / sqrt(var + epsilon), -clip, clip)",
            "normalizer_clip": clip,
            "normalizer_epsilon": NORMALIZER_EPSILON,
        },
        "action": {
            "name": "action",
            "meaning": "delta of the high-level command, in [-1, 1] (tasks/robots/base.py DeltaCommand)",
            "command_limits": task.robot.limits.model_dump(mode="json"),
        },
        "control_rate_hz": CONTROL_RATE_HZ,
        "low_level_controller": task.robot.low_level_controller,
        "preset": run.get("preset"),
        "preset_hash": run.get("preset_hash"),
        "training_run": os.path.relpath(checkpoint.parent.resolve(), out.parent.resolve()),
        "env_steps": state["env_steps"],
        # The training's commit, seed, backend and library versions (None: a checkpoint
        # from before they were recorded).
        "provenance": state.get("provenance"),
    }


def export_policy(checkpoint: Path, to: str, out: Path | None = None) -> Path:
    actor, state = load_actor(checkpoint)
    suffix = {"onnx": ".onnx", "torchscript": ".ts.pt"}[to]
    out = out or checkpoint.with_name(f"policy{suffix}")
    example = torch.zeros(1, int(state["actor"]["normalizer.mean"].shape[0]))
    deployed = _Deployed(actor).eval()

    def write(scratch: Path) -> None:
        if to == "onnx":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)  # the TorchScript-based exporter is enough here
                torch.onnx.export(
                    deployed, (example,), str(scratch), input_names=["actor_obs"], output_names=["action"],
                    dynamic_axes={"actor_obs": {0: "batch"}, "action": {0: "batch"}}, opset_version=ONNX_OPSET,
                    dynamo=False,
                )  # fmt: skip
        else:
            torch.jit.trace(deployed, example).save(str(scratch))

    replace_atomic(out, write)
    metadata = policy_metadata(checkpoint, state, to, out, actor.normalizer.clip)
    write_atomic(out.with_name(out.name + ".json"), json.dumps(metadata, indent=1) + "\n")
    return out


def _observation_layout(task: Task) -> str:
    """Where the actor's observation is assembled: the module and class that define the
    task's `observe`, which a shared base (the tire tasks', box pushing's) may hold."""
    observe = type(task).observe
    return f"{observe.__module__.replace('.', '/')}.py, {observe.__qualname__} (actor part)"
