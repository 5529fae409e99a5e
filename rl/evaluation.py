"""Evaluating a policy: episodes without exploration noise, and their success, crash and
completion-time numbers.

The trainer evaluates its actor on its evaluation environments on a schedule
(`rl.trainer`); `rl.run.evaluate_checkpoint` evaluates a saved one. An episode's record
(`rl.episodes.EpisodeLog`) is kept where the caller asks for one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from rl.completion import completion_times
from rl.episodes import EpisodeLog
from rl.networks import Actor
from tasks.env import Env, StepResult
from tasks.robots.base import CONTROL_DT

_FINISHED_CHECK_STEPS = 25


@dataclass(frozen=True)
class Evaluation:
    success_rate: float
    completion_time_mean_s: float | None
    completion_time_std_s: float | None
    episodes: int
    completion_times_s: tuple[float, ...] = ()  # of the successful episodes
    crash_rate: float = 0.0


def evaluate(
    env: Env,
    actor: Actor,
    episodes: int,
    env_step: Callable[[torch.Tensor], StepResult] | None = None,
    log: EpisodeLog | None = None,
    starts: torch.Tensor | None = None,
) -> Evaluation:
    """Run `episodes` episodes without exploration noise (batches of env.nworld), stepping
    with `env_step` (default `env.step`; a trainer passes its captured one), and, given a
    `log`, keep a record of every episode in it (in episode order). With `starts` (one row
    per episode, `tasks.episode_starts.draw`) the episodes are those, not the env's draws.

    Outcomes stay on the device until a batch ends: on a GPU, asking after every step
    whether a world has finished stalls the run at each step (a 64-world evaluation of a
    20 s task is 1000 of them), so there it asks every `_FINISHED_CHECK_STEPS`. On the CPU
    asking is free, and it asks every step, as the runs in docs/ were measured."""
    successes, crashes, times, done_total = 0, 0, [], 0
    device = next(actor.parameters()).device
    check_every = 1 if env.device.type == "cpu" else _FINISHED_CHECK_STEPS
    env_step = env_step or env.step
    if starts is not None and starts.shape[0] != episodes:
        raise ValueError(f"starts has {starts.shape[0]} rows for {episodes} episodes")
    worlds = torch.arange(env.nworld, device=env.device)
    while done_total < episodes:
        batch = min(env.nworld, episodes - done_total)
        actor_obs, _ = env.reset()
        if starts is not None:
            actor_obs, _ = env.start(starts[done_total : done_total + batch], worlds[:batch])
        running = worlds < batch
        ended_at = torch.zeros(env.nworld, dtype=torch.long, device=env.device)  # steps at the end
        won = torch.zeros(env.nworld, dtype=torch.bool, device=env.device)
        crashed = torch.zeros(env.nworld, dtype=torch.bool, device=env.device)
        if log is not None:
            log.begin(env)
        for step in range(env.task.config.max_steps):
            with torch.no_grad():
                action = actor(actor_obs.to(device)).to(env.device)
            result = env_step(action)
            if log is not None:
                log.step(env, result, running)
            ended = (result.terminated | result.truncated) & running
            ended_at = torch.where(ended, env.steps, ended_at)
            won |= ended & result.success
            crashed |= ended & result.crashed
            running &= ~ended
            actor_obs = result.actor_obs
            if (step + 1) % check_every == 0 and not running.any():
                break
        if log is not None:
            log.end(batch, ended_at, won, crashed)
        order = torch.argsort(ended_at[won] * env.nworld + worlds[won])  # in the order they finished
        successes += int(won.sum())
        crashes += int(crashed.sum())
        times += (ended_at[won][order].float() * CONTROL_DT).tolist()
        done_total += batch
    stats = completion_times(times)
    return Evaluation(successes / episodes, stats.mean_s, stats.std_s, episodes, tuple(times), crashes / episodes)
