"""The wall-clock limit covers the trainer's set-up: a limit that building the worlds and
buffers already spent stops training before its first step."""

from __future__ import annotations

import time
from pathlib import Path

from rl.config import TD3Config
from rl.trainer import Trainer
from tasks.registry import make_task

TINY = {"num_envs": 4, "batch_size": 32, "buffer_size": 1000, "actor_hidden": (32,), "critic_hidden": (32,),
        "eval_interval": 5, "eval_episodes": 2, "learning_starts": 2, "checkpoint_interval": 5}  # fmt: skip


def test_a_limit_spent_in_set_up_stops_before_the_first_step(tmp_path: Path) -> None:
    command_started = time.perf_counter()
    trainer = Trainer(make_task("toy_push"), TD3Config(**TINY), tmp_path / "run", device="cpu")
    set_up_s = time.perf_counter() - command_started
    trainer.train(10_000, progress=False, max_wall_s=set_up_s, clock_started=command_started)
    assert trainer.stopped_early and trainer.env_steps == 0


def test_the_first_call_counts_from_the_trainers_construction_later_ones_from_their_own_start(
    tmp_path: Path,
) -> None:
    trainer = Trainer(make_task("toy_push"), TD3Config(**TINY), tmp_path / "run", device="cpu")
    trainer.train(10_000, progress=False, max_wall_s=1e-9)  # set-up alone took longer
    assert trainer.stopped_early and trainer.env_steps == 0
    trainer.train(3, progress=False, max_wall_s=600.0)
    assert not trainer.stopped_early and trainer.env_steps == 3
