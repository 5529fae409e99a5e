"""Episodes that begin where a trained policy has taken them: the teacher's recovery data.

A policy trained on the teacher's episodes meets states the teacher's own episodes hardly
show it (a box stopped short of its goal, the robot beside it at an angle): they are where
its slow tail comes from. Its own episodes are where those states are. A collection with
`PolicyStarts` lets the policy run each new episode first, without exploration noise, to
its own end (or `max_steps`), and hands over at a step drawn uniformly over the steps it
ran (never the step that ended it); the teacher plans from that state to the episode's end.
Only the teacher's steps are stored, each with its step index in the episode, so every
transition is the teacher's, from a state the policy visits, and a long stall, which
lasts, is where a handover most often lands.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import torch

from rl.dataset import PolicyStartsRecord
from rl.run import load_actor
from tasks.env import Env


@dataclass(frozen=True)
class PolicyStarts:
    checkpoint: Path  # a training run's checkpoint.pt or best.pt
    max_steps: int  # the policy runs at most this many control steps before it hands over

    def record(self) -> PolicyStartsRecord:
        """What a dataset's manifest records: the policy by its file's content (a resume is
        checked on that and `max_steps`; the path is for the reader)."""
        with self.checkpoint.open("rb") as stream:
            digest = hashlib.file_digest(stream, "sha256").hexdigest()
        return PolicyStartsRecord(checkpoint=str(self.checkpoint), checkpoint_sha256=digest, max_steps=self.max_steps)

    def same_policy(self, recorded: PolicyStartsRecord | None) -> bool:
        """Whether a dataset recorded as `recorded` was collected from these starts."""
        if recorded is None:
            return False
        mine = self.record()
        return (mine.checkpoint_sha256, mine.max_steps) == (recorded.checkpoint_sha256, recorded.max_steps)


class Handover:
    def __init__(self, starts: PolicyStarts, task: str, seed: int) -> None:
        """`task`: the collection's, which the policy must have been trained on; `seed`: the
        draws of the handover steps (`seeds.HANDOVER_SEED_OFFSET` apart from the plant's)."""
        if starts.max_steps < 1:
            raise ValueError(f"max_steps={starts.max_steps} must be >= 1")
        self.actor, state = load_actor(starts.checkpoint)
        if state["task"] != task:
            raise ValueError(f"--from-policy {starts.checkpoint}: a policy for {state['task']}, not for {task}")
        self.max_steps = starts.max_steps
        self.generator = torch.Generator().manual_seed(seed)

    @torch.no_grad()
    def advance(self, env: Env, worlds: torch.Tensor) -> torch.Tensor:
        """Let the policy run the fresh episodes in `worlds` and leave each world at its
        handover state; returns each one's step index there. The env's other worlds are
        stepped along and left where they end up (a collection only starts episodes there)."""
        worlds = worlds.to(env.device)
        self.actor.to(env.device)
        states = [env.get_state(worlds)]
        running = torch.ones(worlds.numel(), dtype=torch.bool, device=env.device)
        ran = torch.zeros(worlds.numel(), dtype=torch.long, device=env.device)  # steps each ran before its end
        actor_obs = env.observe()[0]
        if actor_obs.shape[1] != self.actor.normalizer.mean.shape[0]:
            raise ValueError(
                f"the policy observes {self.actor.normalizer.mean.shape[0]} values, this task's actor "
                f"{actor_obs.shape[1]}: it was trained on another observation (task config or version)"
            )
        for _ in range(self.max_steps):
            result = env.step(self.actor(actor_obs.float()))
            # an unstable world ends the policy's run as its episode would end (`PlanningLoop`)
            diverged = ~torch.isfinite(result.critic_obs).all(dim=1) | env.sim.unstable().to(env.device)
            ended = (result.terminated | result.truncated | diverged)[worlds]
            running &= ~ended
            if not running.any():
                break
            ran += running.long()
            states.append(env.get_state(worlds))
            actor_obs = result.actor_obs
        draw = torch.rand(worlds.numel(), generator=self.generator).to(env.device)
        handover = (draw * (ran + 1).double()).long().clamp_max(ran)
        stacked = torch.stack(states)  # (steps + 1, worlds, state)
        env.set_state(stacked[handover, torch.arange(worlds.numel(), device=env.device)], worlds)
        return handover
