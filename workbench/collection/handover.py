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

from rl.run import load_actor
from tasks.env import Env


@dataclass(frozen=True)
class PolicyStarts:
    checkpoint: Path  # a training run's checkpoint.pt or best.pt
    max_steps: int  # the policy runs at most this many control steps before it hands over

    def record(self) -> dict[str, str | int]:
        """What a dataset's manifest records: the policy by its file's content, so a resume
        with another policy at the same path is told apart."""
        digest = hashlib.sha256(self.checkpoint.read_bytes()).hexdigest()
        return {"checkpoint": str(self.checkpoint), "checkpoint_sha256": digest, "max_steps": self.max_steps}


class Handover:
    def __init__(self, starts: PolicyStarts, task: str, seed: int) -> None:
        """`task`: the collection's, which the policy must have been trained on."""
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
        states = [env.get_state(worlds)]
        running = torch.ones(worlds.numel(), dtype=torch.bool, device=env.device)
        ran = torch.zeros(worlds.numel(), dtype=torch.long, device=env.device)  # steps each ran before its end
        actor_obs = env.observe()[0]
        for _ in range(self.max_steps):
            action = self.actor(actor_obs.float().cpu()).to(env.device)
            result = env.step(action)
            ended = (result.terminated | result.truncated)[worlds]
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
