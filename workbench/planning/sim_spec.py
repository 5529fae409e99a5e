"""Where a planner assembly's simulators run and how its sample worlds differ from the plant.

One `SimSpec` is built at the boundary (a command's flags, the page's options, a stored
tune request) and passed whole to the headless loop, the collector and the page's
planner, so none of them rebuilds it from loose values and each setting has one name:
`backend`, `device`, `nthread`, `rollout.substeps`, `rollout.solver_iterations`,
`rollout.integrator`, `compile_step`.
How many worlds run is not a simulator setting and is not here: the preset's
`planner.samples_per_tile` (K) and a collection's `tiles` (M) own it, so the count has
one source and a SimSpec can be shared between a K=8 page and a K=256 collection.
"""

from __future__ import annotations

import copy
import os
import shutil
from dataclasses import dataclass, field
from typing import Literal, get_args

import mujoco

from tasks.robots.base import CONTROL_DT
from tasks.sim import Backend

Integrator = Literal["euler", "implicitfast", "implicit", "rk4"]
# MuJoCo's integrators by the names the CLI and the summaries use.
INTEGRATORS: dict[str, mujoco.mjtIntegrator] = {
    name: getattr(mujoco.mjtIntegrator, f"mjINT_{name.upper()}") for name in get_args(Integrator)
}


def integrator_name(model: mujoco.MjModel) -> str:
    """`model`'s integrator by MuJoCo's own name, lower case ("implicitfast")."""
    return mujoco.mjtIntegrator(model.opt.integrator).name.removeprefix("mjINT_").lower()


def sample_world_physics(model: mujoco.MjModel, substeps: int) -> dict[str, int | str]:
    """The physics the sample worlds planned with, as the plan summaries record it (what
    was used, the scene's own included, unlike `RolloutOptions.record`)."""
    return {
        "rollout_solver_iterations": model.opt.iterations,
        "rollout_substeps": substeps,
        "rollout_integrator": integrator_name(model),
    }


@dataclass(frozen=True)
class RolloutOptions:
    """How the sample worlds' physics differs from the plant's (None: the scene's own).

    Each changes the sample worlds only, at the price of a planning model that differs from
    the plant. `solver_iterations` caps the constraint solver's iterations: on the GPU the
    K worlds iterate until the slowest converges, so the cap bounds a replan's cost.
    `substeps` takes fewer, longer physics steps per control step (1 x 0.02 s instead of
    Spot's 2 x 0.01 s): the planner is physics-bound, so this is the lever on its speed (a
    CPU probe: Spot walks the same to within 3 cm over 5 s). `integrator` swaps the
    scene's integrator (Spot's `implicitfast`; G1's is already `euler`) for another of `INTEGRATORS`:
    semi-implicit `euler` skips factorising the damped mass matrix every step, which is
    about 40% of a Spot box-push step on the CPU (`docs/probes/step_timers.py`)."""

    substeps: int | None = None
    solver_iterations: int | None = None
    integrator: Integrator | None = None

    def __post_init__(self) -> None:
        if self.integrator is not None and self.integrator not in INTEGRATORS:
            raise ValueError(f"rollout integrator {self.integrator!r} is not one of {', '.join(INTEGRATORS)}")

    def model(self, plant: mujoco.MjModel) -> mujoco.MjModel:
        """The plant's model, or a copy with these options applied."""
        if self.solver_iterations is None and self.substeps is None and self.integrator is None:
            return plant
        model = copy.deepcopy(plant)
        if self.solver_iterations is not None:
            model.opt.iterations = self.solver_iterations
        if self.substeps is not None:
            model.opt.timestep = CONTROL_DT / self.substeps
        if self.integrator is not None:
            model.opt.integrator = INTEGRATORS[self.integrator]
        return model

    def named(self) -> dict[str, int | str | None]:
        """Every option (None: the scene's own), under the names the CLI and the summaries use."""
        return {
            "rollout_substeps": self.substeps,
            "rollout_solver_iterations": self.solver_iterations,
            "rollout_integrator": self.integrator,
        }

    def record(self) -> dict[str, int | str]:
        """The options that are set, by `named`'s names."""
        return {name: value for name, value in self.named().items() if value is not None}


@dataclass(frozen=True)
class SimSpec:
    """The simulators of one assembly: the backend and its device (`None`: warp's default
    CUDA device, or the CPU for mujoco), MuJoCo's thread-pool size for the CPU backend
    (`None`: one thread per core), the sample worlds' `rollout` options, and
    `compile_step`: on the CPU, the torch parts of the planner's control step (and of the
    page's plant and predictor steps) compiled with `torch.compile` (`MujocoSimulator.fused`),
    the same computation to float32 rounding; it needs a C++ compiler and makes the first
    replan wait for the compilation."""

    backend: Backend = "mujoco"
    device: str | None = None
    nthread: int | None = None
    rollout: RolloutOptions = field(default_factory=RolloutOptions)
    compile_step: bool = False

    def __post_init__(self) -> None:
        if not self.compile_step:
            return
        if self.backend != "mujoco":
            raise ValueError(
                f"compile_step is for the mujoco backend, not {self.backend}: warp records each step as a CUDA graph"
            )
        compiler = os.environ.get("CXX", "g++")
        if shutil.which(compiler) is None:
            raise ValueError(
                f"compile_step needs a C++ compiler for torch.compile's CPU backend: {compiler!r} is not on PATH "
                "(install g++, or set CXX)"
            )

    def execution(self) -> dict[str, bool]:
        """How the sample worlds' step ran, where not as by default: plan summaries and bench
        ui rows record it beside the physics (bench plan's row names it in `control_step`),
        since it changes the speed (and the float32 rounding) but not what is computed."""
        return {"compile_step": True} if self.compile_step else {}

    @classmethod
    def of(
        cls,
        backend: Backend = "mujoco",
        device: str | None = None,
        rollout_substeps: int | None = None,
        rollout_solver_iterations: int | None = None,
        nthread: int | None = None,
        rollout_integrator: Integrator | None = None,
        compile_step: bool = False,
    ) -> SimSpec:
        """From the flat values a command line or a stored request holds."""
        rollout = RolloutOptions(
            substeps=rollout_substeps, solver_iterations=rollout_solver_iterations, integrator=rollout_integrator
        )
        return cls(backend=backend, device=device, nthread=nthread, rollout=rollout, compile_step=compile_step)


CPU_SIM = SimSpec()  # classic MuJoCo on the CPU's threads, the scene's own physics: the default
