"""How much work each `smpc2rl ablate --budget` does per cell of a grid.

Kept apart from the runner (as `workbench.pipeline.budgets` is for run-preset) so the
CLI lists the names without importing the stack. A figure's cells are ordinary
collect / train / eval runs; a budget says how big each one is and how long the
figures' ladders (dataset sizes, samples per tile) run.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AblationBudget:
    samples: int  # expert dataset size of every cell that does not ablate it
    tiles: int  # M: episodes collected side by side
    train_steps: int  # environment steps per training run (x the preset's num_envs)
    eval_interval: int  # environment steps between the training curve's evaluations
    eval_episodes: int  # episodes per point of the training curve
    final_eval_episodes: int  # `smpc2rl eval` episodes of the trained policy (and, in q1, of the teacher)
    dataset_sizes: tuple[int, ...]  # q2's ladder, smallest first
    samples_per_tile: tuple[int, ...]  # q3's ladder of K, smallest first


ABLATION_BUDGETS = {
    # Two CPU cores (--workers 2): all eight figures on toy_push_cpu with 3 seeds in 62
    # minutes as one `ablate all`, long enough for the policy with expert data to learn
    # the task (docs/reports/ablations/toy_push_cpu says what each took).
    "small": AblationBudget(
        samples=6000,
        tiles=16,
        train_steps=2000,
        eval_interval=250,
        eval_episodes=16,
        final_eval_episodes=32,
        dataset_sizes=(500, 2000, 6000),
        samples_per_tile=(8, 16, 64),
    ),
    # Two CPU cores (--workers 2): spot_reach_cpu's training figure with 2 seeds in 46
    # minutes, 4 runs of about 1,300 s two at a time (docs/reports/ablations/spot_reach_cpu).
    "cpu": AblationBudget(
        samples=10_000,
        tiles=8,
        train_steps=15_000,
        eval_interval=1000,
        eval_episodes=16,
        final_eval_episodes=32,
        dataset_sizes=(2500, 5000, 10_000),
        samples_per_tile=(8, 32, 64),
    ),
    # One GPU (warp backend): a Spot task's figure at a tenth of the paper's data.
    "gpu": AblationBudget(
        samples=150_000,
        tiles=64,
        train_steps=20_000,
        eval_interval=500,
        eval_episodes=64,
        final_eval_episodes=128,
        dataset_sizes=(25_000, 50_000, 100_000, 150_000),
        samples_per_tile=(8, 32, 128, 256),
    ),
    # The paper's scale: 1M samples a dataset, its K ladder, 5 seeds by --seeds 5.
    "paper": AblationBudget(
        samples=1_000_000,
        tiles=256,
        train_steps=100_000,
        eval_interval=500,
        eval_episodes=64,
        final_eval_episodes=512,
        dataset_sizes=(100_000, 250_000, 500_000, 1_000_000),
        samples_per_tile=(8, 32, 128, 256),
    ),
}
