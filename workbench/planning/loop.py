"""Closed-loop SMPC on a separate plant simulation: `smpc2rl plan` and the bench.

The plant runs P episodes side by side (one tile of the planner each); every replan
starts from the plant's exact state (the SMPC expert is privileged in simulation, as in
the paper, and knows each episode's randomised object), and the plant executes the
elite's first N_e steps. Finished episodes are recorded and restarted; a plant world
whose physics goes unstable (non-finite, or reset by MuJoCo) ends its episode, which
is counted as diverged and not as a success.
"""

from __future__ import annotations

import copy
import statistics
import sys
import time
from dataclasses import dataclass, field

import mujoco
import torch

from costs.base import CostModel
from tasks.base import ContactMode, Task
from tasks.env import Env, StepResult
from tasks.robots.base import CONTROL_DT
from tasks.sim import Backend
from workbench.planning.smpc import SMPC, PlannerConfig
from workbench.planning.tiling import share_objects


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
            "completion_time_mean_s": round(statistics.fmean(times), 3) if times else None,
            "completion_time_std_s": round(statistics.pstdev(times), 3) if len(times) > 1 else 0.0,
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


def sample_world_model(
    plant: mujoco.MjModel, solver_iterations: int | None = None, substeps: int | None = None
) -> mujoco.MjModel:
    """The plant's model, or a copy with the rollout options of PlanningLoop applied (an
    Env of it takes `physics_substeps=substeps`)."""
    if solver_iterations is None and substeps is None:
        return plant
    model = copy.deepcopy(plant)
    if solver_iterations is not None:
        model.opt.iterations = solver_iterations
    if substeps is not None:
        model.opt.timestep = CONTROL_DT / substeps
    return model


class PlanningLoop:
    """A plant and a tiled planner over it, P episodes in parallel."""

    def __init__(
        self,
        task: Task,
        cost: CostModel,
        config: PlannerConfig,
        backend: Backend = "mujoco",
        parallel: int = 1,
        seed: int = 0,
        nthread: int | None = None,
        capture: bool = True,
        rollout_solver_iterations: int | None = None,
        rollout_substeps: int | None = None,
    ) -> None:
        """Both rollout options change the sample worlds only (the plant keeps the scene's
        own physics), at the price of a planning model that differs from the plant.
        `rollout_solver_iterations` caps the constraint solver's iterations: on the GPU the
        K worlds iterate until the slowest converges, so the cap bounds a replan's cost.
        `rollout_substeps` takes fewer, longer physics steps per control step (1 x 0.02 s
        instead of Spot's 2 x 0.01 s): the planner is physics-bound, so this is the lever
        on its speed (a CPU probe: Spot walks the same to within 3 cm over 5 s)."""
        self.task = task
        self.plant = Env(task, backend, nworld=parallel, seed=seed, nthread=nthread)
        worlds = parallel * config.samples_per_tile
        model = sample_world_model(self.plant.model, rollout_solver_iterations, rollout_substeps)
        self.rollouts = Env(
            task, backend, nworld=worlds, seed=seed + 1, nthread=nthread, model=model, physics_substeps=rollout_substeps
        )
        self.smpc = SMPC(config, self.rollouts, cost, tiles=parallel, seed=seed, capture=capture)
        self.parallel = parallel
        # Eagerly a plant step is a few hundred small kernels (~5 ms on an H100), a quarter
        # of a coarse planning cycle; replayed as a graph it is one launch. Recording resets
        # every plant world, so it comes before the objects are shared with the planner.
        self.plant_step = self.plant.captured_step() if capture else self.plant.step
        share_objects(self.plant, self.rollouts, torch.arange(parallel), config.samples_per_tile)

    def restart(self, worlds: torch.Tensor) -> None:
        self.plant.reset(worlds)
        self.smpc.reset_warm_start(worlds)
        share_objects(self.plant, self.rollouts, worlds, self.smpc.config.samples_per_tile)

    def run(self, episodes: int, progress: bool = True, max_wall_s: float | None = None) -> PlanStats:
        """Run `episodes` episodes; `simulated_s` is plant time (all worlds advance together).

        `max_wall_s` stops at the first replan after that many seconds, with the episodes
        still running counted as unfinished: a CI job or any time-limited run has a fixed
        end, and a cut-off run should still say what it measured."""
        if episodes < 1:
            raise ValueError(f"episodes={episodes} must be >= 1")
        if max_wall_s is not None and max_wall_s <= 0:
            raise ValueError(f"max_wall_s={max_wall_s} must be > 0")
        stats = PlanStats()
        plant, n_e = self.plant, self.smpc.config.execution_steps
        started_at = time.perf_counter()
        started = self.parallel
        active = torch.arange(self.parallel, device=plant.device) < episodes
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
                stats.simulated_s += CONTROL_DT
                counting = active & ~fresh
                for mode in result.contact_mode[counting].tolist():
                    stats.mode_counts[mode] += 1
                diverged = ~torch.isfinite(result.critic_obs).all(dim=1) | plant.sim.unstable().to(active.device)
                finished = (result.terminated | result.truncated | diverged) & counting
                for world in torch.nonzero(finished).flatten().tolist():
                    self._record(stats, world, result, bool(diverged[world]))
                    if started < episodes:
                        started += 1
                        fresh[world] = True
                    else:
                        active[world] = False
                restart = torch.nonzero(finished & fresh).flatten()
                if restart.numel():
                    self.restart(restart)
            if progress:
                self._progress(stats, episodes, started_at)
        stats.wall_s = time.perf_counter() - started_at
        plant.sim.check_overflow()
        if progress:
            print(file=sys.stderr)
        return stats

    def _record(self, stats: PlanStats, world: int, result: StepResult, diverged: bool) -> None:
        stats.episodes += 1
        if diverged:
            stats.diverged += 1
            print(f"\nplant world {world} diverged (unstable physics); episode invalid, reset", file=sys.stderr)
        elif bool(result.success[world]):
            stats.successes += 1
            stats.completion_times_s.append(float(self.plant.steps[world]) * CONTROL_DT)
        elif bool(result.crashed[world]):
            stats.crashes += 1

    @staticmethod
    def _progress(stats: PlanStats, episodes: int, started: float) -> None:
        elapsed = time.perf_counter() - started
        done = stats.episodes
        eta = elapsed / done * (episodes - done) if done else float("nan")
        bar = "#" * round(30 * done / episodes)
        print(
            f"\r[{bar:<30}] {done}/{episodes} episodes, success {stats.success_rate:.0%}, "
            f"{stats.simulated_s / max(elapsed, 1e-9):.2f}x real time, "
            f"ETA {eta:.0f} s",
            end="",
            file=sys.stderr,
            flush=True,
        )
