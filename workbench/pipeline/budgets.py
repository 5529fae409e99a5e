"""How much work each `smpc2rl run-preset --budget` does, stage by stage.

Kept apart from the runner so the CLI can list the names without importing the stack.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Budget:
    teacher_episodes: int
    teacher_parallel: int
    samples: int
    tiles: int
    train_steps: int
    eval_episodes: int
    sim2sim_episodes: int


BUDGETS = {
    # Two CPU cores, minutes: enough for toy_push end to end (CI runs it).
    "small": Budget(16, 16, 6000, 16, 4000, 64, 50),
    # Two CPU cores, about an hour: a Spot task end to end (spot_reach_cpu learns at this scale).
    "cpu": Budget(32, 16, 20_000, 8, 40_000, 64, 50),
    # One GPU for about half an hour: a Spot task's dataset in minutes, training split into
    # calls with --train-wall-s (each call reports on the checkpoint it reached).
    "gpu": Budget(50, 50, 150_000, 64, 20_000, 100, 100),
    # The paper's scale (1M expert samples per task, ~4 GPU hours): a GPU run, resumable across calls.
    "paper": Budget(50, 50, 1_000_000, 256, 100_000, 100, 100),
}
