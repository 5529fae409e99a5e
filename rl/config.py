"""Every TD3 hyperparameter in one validated model, defaulting to the paper's Table 2.

The paper's changes to TD3 are switches here, so each can be ablated: `expert_mixing`
(half of each batch from the SMPC dataset until evaluated success passes
`phase_out_threshold`), `bounded_critic` (tanh output inside the return bounds), and
`asymmetric` (the critic sees exact observations, the actor noisy ones). So is one of
TD3's own: `clipped_double_q` (the twin targets' minimum; off, their mean, as FastTD3
offers for its manipulation tasks). `expert_return_floor` is not the paper's: an expert
transition's target is held at or above the return its episode realised (Monte Carlo
augmented actor-critic, Wilcox et al. 2022), so the critic cannot value the teacher's
actions below what they achieved while the learner's own policy still fails. Nor is
`recovery_fraction`: the teacher's transitions from a trained policy's states (`train
--recovery-dataset`) in a buffer of their own, a share of every batch for the whole run,
so that data outlives the phase-out. The reward the learner sees is the task's sparse
reward, times `reward_scale`; nothing dense.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, model_validator

from rl.precision import Precision
from tasks.registry import TASKS
from tasks.strict import StrictModel

# A hidden layer's width, and a network's depth: at least one layer of at least one unit.
Width = Annotated[int, Field(ge=1, le=65536)]
Hidden = Annotated[tuple[Width, ...], Field(min_length=1, max_length=16)]
# Counts of steps or episodes: anything larger is a typo, not a run.
MAX_COUNT = 10**9


class TD3Config(StrictModel):
    buffer_size: int = Field(default=2**24, ge=1, le=2**31, description="online replay capacity, transitions")
    gradient_steps: int = Field(default=8, ge=1, le=1024, description="N_grad: updates per environment step")
    batch_size: int = Field(default=8192, ge=2, le=2**20, description="N_b")
    gamma: float = Field(default=0.99, gt=0, lt=1)
    n_step: int = Field(default=1, ge=1, le=64, description="n-step returns; 1 is the paper's plain TD3")
    tau: float = Field(default=0.005, gt=0, le=1, description="Polyak factor of the target networks")
    actor_lr: float = Field(default=3e-4, gt=0, le=1)
    critic_lr: float = Field(default=1e-4, gt=0, le=1)
    policy_delay: int = Field(default=2, ge=1, le=1024, description="critic updates per actor update")
    smoothing_noise: float = Field(default=0.05, ge=0, le=1, description="target policy smoothing std")
    smoothing_clip: float = Field(default=0.1, ge=0, le=1)
    action_regularization: float = Field(default=5e-4, ge=0, le=1, description="weight of the actor's mean a^2")
    reward_scale: float = Field(default=0.01, gt=0, le=1)
    phase_out_threshold: float | None = Field(
        default=0.1, ge=0, le=1, description="eta: success rate ending expert mixing; null: never"
    )
    expert_fraction: float = Field(default=0.5, ge=0, le=1, description="share of a batch from the expert data")
    expert_mixing: bool = True
    recovery_fraction: float = Field(
        default=0.0,
        ge=0,
        lt=1,
        description="share of every batch from the recovery dataset (`train --recovery-dataset`) for the whole "
        "run, after the phase-out too (not the paper's); 0: the recovery data joins the expert data and is "
        "phased out with it",
    )
    bounded_critic: bool = True
    clipped_double_q: bool = Field(
        default=True,
        description="bootstrap from the twin targets' minimum (TD3); off: their mean. Under the sparse "
        "-1 reward the minimum's per-step bias is multiplied by 1/(1-gamma) where success is out of reach",
    )
    asymmetric: bool = True
    expert_return_floor: bool = Field(
        default=False,
        description="hold expert transitions' TD targets at or above their episode's realised return (not the paper's)",
    )
    random_episode_start: bool = Field(
        default=False,
        description="start each exploration world's first episode at a random elapsed step, so time "
        "limits (and resets) spread out instead of ending all worlds' episodes at once",
    )
    exploration_noise_min: float = Field(default=0.05, ge=0, le=1, description="per-env noise std, lowest")
    exploration_noise_max: float = Field(default=0.4, ge=0, le=1, description="per-env noise std, highest")
    num_envs: int = Field(default=1024, ge=1, le=1_000_000)
    learning_starts: int = Field(
        default=10, ge=0, le=MAX_COUNT, description="environment steps before the first update"
    )
    actor_hidden: Hidden = (512, 256, 128)
    critic_hidden: Hidden = (1024, 512, 256)
    eval_interval: int = Field(default=500, ge=1, le=MAX_COUNT, description="environment steps between evaluations")
    eval_episodes: int = Field(default=64, ge=1, le=1_000_000)
    checkpoint_interval: int = Field(default=2000, ge=1, le=MAX_COUNT)
    precision: Precision = Field(
        default="fp32",
        description="learner matmuls: fp32 (exact), tf32 (CUDA tensor cores) or bf16 (autocast, as FastTD3); "
        "each runs as fp32 on a device without native support",
    )
    cuda_graph: bool = Field(
        default=False,
        description="replay updates and environment steps as captured CUDA graphs (CUDA only; else eager)",
    )
    cpu_update_threads: int = Field(
        default=1,
        ge=1,
        le=1024,
        description="torch threads for the updates on a CPU device; more than one only on cores nothing "
        "else uses (2 on an idle 2-core machine: 1.23x the transitions/s; on busy cores far slower)",
    )
    checkpoint_buffer: bool = Field(
        default=True,
        description="keep the online buffer in checkpoints; off for GPU-size buffers (a resume refills it)",
    )
    refill_paced_updates: bool = Field(
        default=True,
        description="after a resume from a checkpoint without the online buffer, the gradient steps per "
        "environment step grow with the refilled buffer: gradient_steps times the share of the saved buffer's "
        "transitions held again, at least 1. At the full rate from the start, the first updates fit a few "
        "thousand fresh transitions many times over, and a learnt policy can fall apart. The cost: the refill's "
        "updates (a resumed run takes about half its gradient steps until the buffer is full again); off: the "
        "full rate once learning_starts is reached",
    )

    @model_validator(mode="after")
    def _consistent(self) -> TD3Config:
        if self.exploration_noise_min > self.exploration_noise_max:
            raise ValueError(
                f"exploration_noise_min={self.exploration_noise_min} must be <= "
                f"exploration_noise_max={self.exploration_noise_max}"
            )
        if self.recovery_fraction > 0:
            # every source the settings name gets rows of each batch
            recovery_rows = self.recovery_rows
            online_rows = self.batch_size - self.expert_rows - recovery_rows
            if recovery_rows < 1:
                raise ValueError(
                    f"recovery_fraction={self.recovery_fraction} gives no row of a batch_size={self.batch_size} "
                    f"batch: at least {0.5 / self.batch_size:.4g}"
                )
            if online_rows < 1:
                raise ValueError(
                    f"expert_fraction={self.expert_fraction} + recovery_fraction={self.recovery_fraction} leave no "
                    f"row of a batch_size={self.batch_size} batch to the online buffer: their sum must be < 1"
                )
        return self

    @property
    def expert_rows(self) -> int:
        """Rows of a batch from the expert data while it is mixed in (`rl.buffer.MixedReplay`)."""
        return round(self.batch_size * self.expert_fraction)

    @property
    def recovery_rows(self) -> int:
        """Rows of every batch from recovery data kept apart."""
        return round(self.batch_size * self.recovery_fraction)


def for_task(task: str, **overrides: object) -> TD3Config:
    """The paper's settings with the task's own (`Task.training_overrides`, e.g. G1's critic
    lr 5e-4 and action regularisation 8e-4), then `overrides` over both."""
    if task not in TASKS:
        raise ValueError(f"task={task!r} must be one of {', '.join(TASKS)}")
    return TD3Config(**{**TASKS[task].training_overrides, **overrides})
