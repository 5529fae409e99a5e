"""One planner assembly: a plant, the planner's M x K sample worlds and the SMPC over them.

The headless loop (`PlanningLoop`), tiled collection (`Collector`) and the page's planner
(`LivePlanner`) all plan the same way: tile i's K sample worlds start from world i of a
plant (or episode-start) env and carry its randomised object; the sample worlds may use
coarser physics than the plant (`SimSpec.rollout`); the seeds come from one run seed. This
module builds that wiring, so the three share the options and cannot drift apart.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from costs.base import CostModel
from tasks.base import Task
from tasks.env import Env, StepResult
from workbench.planning.seeds import ROLLOUT_SEED_OFFSET
from workbench.planning.sim_spec import CPU_SIM, SimSpec
from workbench.planning.smpc import SMPC, PlannerConfig
from workbench.planning.tiling import share_objects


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
    sim: SimSpec,
    seed: int,
) -> Env:
    """The M x K sample worlds of `plant`'s model with `sim.rollout` applied; their objects
    are the env's own until shared (`Assembly.share_objects`, `tiling.share_objects`)."""
    return Env(
        task,
        sim.backend,
        nworld=tiles * samples_per_tile,
        seed=seed + ROLLOUT_SEED_OFFSET,
        nthread=sim.nthread,
        device=sim.device,
        model=sim.rollout.model(plant.model),
        physics_substeps=sim.rollout.substeps,
        compile_fused=sim.compile_step,
    )


def assemble(
    task: Task,
    cost: CostModel,
    config: PlannerConfig,
    tiles: int = 1,
    sim: SimSpec = CPU_SIM,
    seed: int = 0,
    capture: bool = True,
    capture_plant_step: bool = False,
) -> Assembly:
    """The plant (seed `seed`), its sample worlds (`seed + ROLLOUT_SEED_OFFSET`) and the SMPC
    (sampling seed `seed`), with every tile's sample worlds given its plant world's object.

    `capture=False` runs the planner's control step eagerly (see `SMPC`). With
    `capture_plant_step`, `plant_step` replays the plant's step as one CUDA graph where the
    backend records one: eagerly a plant step is a few hundred small kernel launches, a
    large share of a coarse planning cycle on a GPU (docs/BENCHMARKS.md). Recording resets every plant world, so it
    comes before the objects are shared."""
    plant = Env(
        task,
        sim.backend,
        nworld=tiles,
        seed=seed,
        nthread=sim.nthread,
        device=sim.device,
        compile_fused=sim.compile_step,
    )
    rollouts = sample_worlds(task, plant, tiles, config.samples_per_tile, sim, seed)
    smpc = SMPC(config, rollouts, cost, tiles=tiles, seed=seed, capture=capture)
    plant_step = plant.captured_step() if capture_plant_step else plant.step
    assembly = Assembly(plant, rollouts, smpc, plant_step)
    assembly.share_objects(torch.arange(tiles))
    return assembly
