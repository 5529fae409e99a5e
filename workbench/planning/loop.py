"""Closed-loop SMPC on a separate plant simulation: `smpc2rl plan` and the bench.

The plant runs P episodes side by side (one tile of the planner each); every replan
starts from the plant's exact state (the SMPC expert is privileged in simulation, as in
the paper, and knows each episode's randomised object), and the plant executes the
elite's first N_e steps. Finished episodes are recorded and restarted; a plant world
whose physics goes unstable (non-finite, or reset by MuJoCo) ends its episode, which
is counted as diverged and not as a success.
"""

from __future__ import annotations

import logging
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import torch
from tqdm import tqdm

from costs.base import CostModel
from rl.completion import completion_times
from tasks.base import ContactMode, Task
from tasks.env import StepResult
from tasks.robots.base import CONTROL_DT
from workbench.planning.assembly import assemble
from workbench.planning.sim_spec import CPU_SIM, SimSpec
from workbench.planning.smpc import PlannerConfig

log = logging.getLogger(__name__)


class EpisodeOutcome(NamedTuple):
    world: int  # the plant world it ran in
    episode: int  # in the order episodes started: the row of `starts` where a run had them
    succeeded: bool
    length_s: float


@dataclass
class PlanStats:
    episodes: int = 0
    successes: int = 0
    crashes: int = 0
    diverged: int = 0
    completion_times_s: list[float] = field(default_factory=list)
    mode_counts: list[int] = field(default_factory=lambda: [0] * len(ContactMode))
    simulated_s: float = 0.0
    wall_s: float = 0.0
    plan_s: list[float] = field(default_factory=list)
    invalid_rollouts: int = 0
    unfinished: int = 0  # still running when the wall-clock cap stopped the run
    # Each finished episode in the order it ended. With as many worlds as episodes nothing
    # restarts, so world i is episode i.
    episode_outcomes: list[EpisodeOutcome] = field(default_factory=list)

    @property
    def success_rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0

    @property
    def real_time_factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s else 0.0

    def mode_shares(self) -> dict[str, float]:
        total = sum(self.mode_counts[1:])
        return {mode.name.lower(): (self.mode_counts[mode] / total if total else 0.0) for mode in list(ContactMode)[1:]}

    def summary(self) -> dict[str, float | int | dict]:
        times = self.completion_times_s
        return {
            "episodes": self.episodes,
            "success_rate": round(self.success_rate, 4),
            **completion_times(times).rounded(),
            "crashes": self.crashes,
            "diverged": self.diverged,
            "real_time_factor": round(self.real_time_factor, 3),
            "plan_time_mean_ms": round(1000 * statistics.fmean(self.plan_s), 2) if self.plan_s else None,
            "invalid_rollouts": self.invalid_rollouts,
            "contact_mode_shares": {k: round(v, 3) for k, v in self.mode_shares().items()},
            **(self._cut_short() if self.unfinished else {}),
        }

    def _cut_short(self) -> dict[str, float | int]:
        """Side by side, the unfinished episodes are the slow ones, so the finished ones'
        rate flatters: say how many were cut off, how far the plant had got (the longest an
        unfinished episode can have run), and what the rate is if all of them fail."""
        return {
            "unfinished": self.unfinished,
            "plant_s_at_cut": round(self.simulated_s, 2),
            "success_rate_if_unfinished_fail": round(self.successes / (self.episodes + self.unfinished), 4),
        }


class PlanningLoop:
    """A plant and a tiled planner over it, P episodes in parallel."""

    def __init__(
        self,
        task: Task,
        cost: CostModel,
        config: PlannerConfig,
        sim: SimSpec = CPU_SIM,
        parallel: int = 1,
        seed: int = 0,
        capture: bool = True,
    ) -> None:
        """`sim`: where the plant and the sample worlds run, and how the sample worlds'
        physics differs (`SimSpec`); with `capture` the planner's control step and the
        plant's step replay as CUDA graphs."""
        self.task = task
        self.sim = sim
        self.assembly = assemble(
            task, cost, config, tiles=parallel, sim=sim, seed=seed, capture=capture, capture_plant_step=capture
        )
        self.plant, self.rollouts, self.smpc = self.assembly.plant, self.assembly.rollouts, self.assembly.smpc
        self.plant_step = self.assembly.plant_step
        self.parallel = parallel

    def restart(self, worlds: torch.Tensor, starts: torch.Tensor | None = None) -> None:
        """New episodes in `worlds`: drawn by the plant, or from `starts` rows (one each)."""
        if starts is None:
            self.plant.reset(worlds)
        else:
            self.plant.start(starts, worlds)
        self.smpc.reset_warm_start(worlds)
        self.assembly.share_objects(worlds)

    def run(
        self,
        episodes: int,
        progress: bool = True,
        max_wall_s: float | None = None,
        starts: torch.Tensor | None = None,
        on_step: Callable[[StepResult], None] | None = None,
    ) -> PlanStats:
        """Run `episodes` episodes; `simulated_s` is plant time (all worlds advance together).

        `max_wall_s` stops at the first replan after that many seconds, with the episodes
        still running counted as unfinished: a CI job or any time-limited run has a fixed
        end, and a cut-off run should still say what it measured. With `starts` (one row
        per episode, `tasks.episode_starts.draw`) the episodes are those, in that order,
        so a policy evaluated on the same rows faces the same episodes. `on_step` sees every
        plant step's result as it happens (a recorder of the plant's frames; an exception it
        raises ends the run)."""
        if episodes < 1:
            raise ValueError(f"episodes={episodes} must be >= 1")
        if max_wall_s is not None and max_wall_s <= 0:
            raise ValueError(f"max_wall_s={max_wall_s} must be > 0")
        if starts is not None and starts.shape[0] != episodes:
            raise ValueError(f"starts has {starts.shape[0]} rows for {episodes} episodes")
        stats = PlanStats()
        plant, n_e = self.plant, self.smpc.config.execution_steps
        started_at = time.perf_counter()
        started = min(self.parallel, episodes)
        active = torch.arange(self.parallel, device=plant.device) < episodes
        self._episode_of = list(range(self.parallel))
        if starts is not None:
            self.restart(torch.arange(started, device=plant.device), starts[:started])
        bar = tqdm(total=episodes, unit="episode", disable=not progress, file=sys.stderr, dynamic_ncols=True)
        while active.any():
            if max_wall_s is not None and time.perf_counter() - started_at > max_wall_s:
                stats.unfinished = int(active.sum())
                break
            plan = self.smpc.plan(plant.get_state())
            stats.plan_s.append(plan.seconds)
            stats.invalid_rollouts += plan.invalid
            fresh = torch.zeros_like(active)  # restarted within this chunk: hold still
            for step in range(n_e):
                action = torch.where(fresh[:, None], 0.0, plan.actions[:, step])
                result = self.plant_step(action)
                if on_step is not None:
                    on_step(result)
                stats.simulated_s += CONTROL_DT
                counting = active & ~fresh
                for mode in result.contact_mode[counting].tolist():
                    stats.mode_counts[mode] += 1
                diverged = ~torch.isfinite(result.critic_obs).all(dim=1) | plant.sim.unstable().to(active.device)
                finished = (result.terminated | result.truncated | diverged) & counting
                next_episode = started
                for world in torch.nonzero(finished).flatten().tolist():
                    self._record(stats, world, result, bool(diverged[world]))
                    if started < episodes:
                        self._episode_of[world] = started
                        started += 1
                        fresh[world] = True
                    else:
                        active[world] = False
                restart = torch.nonzero(finished & fresh).flatten()
                if restart.numel():
                    rows = None if starts is None else starts[next_episode:started]
                    self.restart(restart, rows)
            bar.update(stats.episodes - bar.n)
            bar.set_postfix_str(
                f"success {stats.success_rate:.0%}, "
                f"{stats.simulated_s / max(time.perf_counter() - started_at, 1e-9):.2f}x real time"
            )
        bar.close()
        stats.wall_s = time.perf_counter() - started_at
        plant.sim.check_overflow()
        return stats

    def _record(self, stats: PlanStats, world: int, result: StepResult, diverged: bool) -> None:
        stats.episodes += 1
        succeeded = not diverged and bool(result.success[world])
        length_s = float(self.plant.steps[world]) * CONTROL_DT
        stats.episode_outcomes.append(EpisodeOutcome(world, self._episode_of[world], succeeded, length_s))
        if diverged:
            stats.diverged += 1
            log.warning("plant world %d diverged (unstable physics); episode invalid, reset", world)
        elif bool(result.success[world]):
            stats.successes += 1
            stats.completion_times_s.append(float(self.plant.steps[world]) * CONTROL_DT)
        elif bool(result.crashed[world]):
            stats.crashes += 1
