"""A preset's training settings and a TD3 run started from a preset: the one place where
the preset schema meets `rl`, so the learner itself never reads presets."""

from __future__ import annotations

from pathlib import Path

from rl.config import TD3Config, for_task
from rl.distributed import SINGLE, Group
from rl.run import train
from tasks.sim import Backend
from workbench.presets import Preset


def td3_config(preset: Preset, **overrides: object) -> TD3Config:
    """The task's TD3 settings, then the preset's `training` overrides, then the caller's
    (a `None` override keeps the value below it)."""
    return for_task(preset.task, **{**preset.training, **{k: v for k, v in overrides.items() if v is not None}})


def train_preset(
    preset: Preset,
    dataset: Path | None,
    out: Path,
    env_steps: int,
    backend: Backend = "mujoco",
    seed: int = 0,
    max_wall_s: float | None = None,
    group: Group = SINGLE,
    device: str | None = None,
    progress: bool = True,
    recovery: Path | None = None,
    **overrides: object,
) -> dict:
    """`rl.run.train` on the preset's task with its settings; `run.json` names the preset."""
    return train(
        preset.task,
        preset.task_config,
        td3_config(preset, **overrides),
        dataset,
        out,
        env_steps,
        backend=backend,
        seed=seed,
        max_wall_s=max_wall_s,
        group=group,
        device=device,
        provenance={"preset": preset.name, "preset_hash": preset.content_hash},
        progress=progress,
        recovery=recovery,
    )
