"""A preset's training settings and a TD3 run started from a preset: the one place where
the preset schema meets `rl`, so the learner itself never reads presets."""

from __future__ import annotations

from rl.config import TD3Config, for_task
from rl.run import TrainingRun, train
from workbench.presets import Preset


def td3_config(preset: Preset, **overrides: object) -> TD3Config:
    """The task's TD3 settings, then the preset's `training` overrides, then the caller's
    (a `None` override keeps the value below it)."""
    return for_task(preset.task, **{**preset.training, **{k: v for k, v in overrides.items() if v is not None}})


def refuse_recovery_training(preset: Preset, command: str) -> None:
    """`command` collects only the teacher's own dataset, so a preset whose training needs
    recovery data (`training.recovery_fraction`) is refused before anything runs."""
    if td3_config(preset).recovery_fraction > 0:
        raise ValueError(
            f"preset {preset.name}: training.recovery_fraction needs a recovery dataset, which {command} does not "
            "collect: `collect --from-policy` it, then `train --recovery-dataset`"
        )


def train_preset(preset: Preset, run: TrainingRun, **overrides: object) -> dict:
    """`rl.run.train` on the preset's task with its settings (and `overrides` over them);
    `run.json` names the preset."""
    provenance = {"preset": preset.name, "preset_hash": preset.content_hash}
    return train(preset.task, preset.task_config, td3_config(preset, **overrides), run, provenance)
