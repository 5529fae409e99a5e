"""One planner assembly: a plant, the planner's M x K sample worlds and the SMPC over them.

The headless loop (`PlanningLoop`), tiled collection (`Collector`) and the page's planner
(`LivePlanner`) all plan the same way: tile i's K sample worlds start from world i of a
plant (or episode-start) env and carry its randomised object; the sample worlds may use
coarser physics than the plant (`RolloutOptions`); the seeds come from one run seed. This
module builds that wiring, so the three share the options and cannot drift apart.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import torch

from costs.base import CostModel
from tasks.base import Task
from tasks.env import Env, StepResult
from tasks.robots.base import CONTROL_DT
from tasks.sim import Backend
from workbench.planning.seeds import ROLLOUT_SEED_OFFSET
from workbench.planning.smpc import SMPC, PlannerConfig
from workbench.planning.tiling import share_objects


@dataclass(frozen=True)
class RolloutOptions:
    """How the sample worlds' physics differs from the plant's (None: the scene's own).

    Both change the sample worlds only, at the price of a planning model that differs from
    the plant. `solver_iterations` caps the constraint solver's iterations: on the GPU the
    K worlds iterate until the slowest converges, so the cap bounds a replan's cost.
    `substeps` takes fewer, longer physics steps per control step (1 x 0.02 s instead of
    Spot's 2 x 0.01 s): the planner is physics-bound, so this is the lever on its speed (a
    CPU probe: Spot walks the same to within 3 cm over 5 s)."""

    substeps: int | None = None
    solver_iterations: int | None = None

    def model(self, plant: mujoco.MjModel) -> mujoco.MjModel:
        """The plant's model, or a copy with these options applied."""
        if self.solver_iterations is None and self.substeps is None:
            return plant
        model = copy.deepcopy(plant)
        if self.solver_iterations is not None:
            model.opt.iterations = self.solver_iterations
        if self.substeps is not None:
            model.opt.timestep = CONTROL_DT / self.substeps
        return model

    def record(self) -> dict[str, int]:
        """The options that are set, under the names the CLI and the summaries use."""
        named = {"rollout_substeps": self.substeps, "rollout_solver_iterations": self.solver_iterations}
        return {name: value for name, value in named.items() if value is not None}


@dataclass(frozen=True)
class Assembly:
    """A plant of M worlds, M x K sample worlds whose tiles carry the plant's objects, and
    the planner over them."""

    plant: Env
    rollouts: Env
    smpc: SMPC
    plant_step: Callable[[torch.Tensor], StepResult]  # the plant's step, captured where asked

    def share_objects(self, tiles: torch.Tensor) -> None:
        """After plant worlds `tiles` start new episodes: their sample worlds take the new objects."""
        share_objects(self.plant, self.rollouts, tiles, self.smpc.config.samples_per_tile)


def sample_worlds(
    task: Task,
    plant: Env,
    tiles: int,
    samples_per_tile: int,
    backend: Backend,
    seed: int,
    rollout: RolloutOptions,
    device: str | None = None,
    nthread: int | None = None,
) -> Env:
    """The M x K sample worlds of `plant`'s model with `rollout` applied; their objects are
    the env's own until shared (`Assembly.share_objects`, `tiling.share_objects`)."""
    return Env(
        task,
        backend,
        nworld=tiles * samples_per_tile,
        seed=seed + ROLLOUT_SEED_OFFSET,
        nthread=nthread,
        device=device,
        model=rollout.model(plant.model),
        physics_substeps=rollout.substeps,
    )


def assemble(
    task: Task,
    cost: CostModel,
    config: PlannerConfig,
    tiles: int = 1,
    backend: Backend = "mujoco",
    seed: int = 0,
    rollout: RolloutOptions = RolloutOptions(),
    device: str | None = None,
    nthread: int | None = None,
    capture: bool = True,
    capture_plant_step: bool = False,
) -> Assembly:
    """The plant (seed `seed`), its sample worlds (`seed + ROLLOUT_SEED_OFFSET`) and the SMPC
    (sampling seed `seed`), with every tile's sample worlds given its plant world's object.

    `capture=False` runs the planner's control step eagerly (see `SMPC`). With
    `capture_plant_step`, `plant_step` replays the plant's step as one CUDA graph where the
    backend records one: eagerly a plant step is a few hundred small kernels (~5 ms on an
    H100), a quarter of a coarse planning cycle. Recording resets every plant world, so it
    comes before the objects are shared."""
    plant = Env(task, backend, nworld=tiles, seed=seed, nthread=nthread, device=device)
    rollouts = sample_worlds(task, plant, tiles, config.samples_per_tile, backend, seed, rollout, device, nthread)
    smpc = SMPC(config, rollouts, cost, tiles=tiles, seed=seed, capture=capture)
    plant_step = plant.captured_step() if capture_plant_step else plant.step
    assembly = Assembly(plant, rollouts, smpc, plant_step)
    assembly.share_objects(torch.arange(tiles))
    return assembly
