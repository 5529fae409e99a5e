"""What the command-line settings that no settings model holds mean, and their bounds.

Planner and training flags come from their own models (PlannerConfig, an optimizer's
Config, TD3Config); the rest of what commands take (how many dataset samples, episodes,
tiles, how long to run, the sample worlds' physics, sim2sim's disturbances; CollectSettings
and Disturbances are dataclasses without field bounds) is declared here once, so every
command that takes one spells, bounds and explains it the same way. Nothing builds an
`Options`: its fields are the declarations.
"""

from __future__ import annotations

from pydantic import BaseModel, Field

from tasks.ranges import MAX_WIDEN_FACTOR
from tasks.sim import Backend
from workbench.planning.sim_spec import Integrator
from workbench.ui.redraw import MAX_RENDER_HZ

SECONDS = {"unit": "seconds"}


class Options(BaseModel):
    backend: Backend = Field(default="mujoco", description="simulator: mujoco (CPU threads) or warp (CUDA)")
    seed: int = Field(default=0, description="random seed")
    tiles: int = Field(ge=1, description="M: episodes planned side by side")
    dataset_samples: int = Field(ge=1, description="expert samples to collect: stop once this many are stored")
    episodes: int = Field(ge=1, description="episodes to run")
    max_wall_s: float = Field(gt=0, le=7 * 86400, description="stop after this many seconds", json_schema_extra=SECONDS)
    seconds: float = Field(gt=0, le=3600, description="how long to run", json_schema_extra=SECONDS)
    rollout_substeps: int = Field(
        ge=1,
        description="physics steps per control step in the sample worlds only (timestep 0.02 s / N; "
        "default the robot's)",
    )
    rollout_iterations: int = Field(ge=1, description="cap the solver's iterations in the sample worlds only")
    rollout_integrator: Integrator = Field(
        description="the sample worlds' integrator only (default the scene's: implicitfast for Spot); "
        "euler is cheaper per step"
    )
    shard_samples: int = Field(ge=1, description="samples per dataset shard")
    render_hz: int = Field(
        ge=1,
        le=MAX_RENDER_HZ,
        description="the page's scene redraws per second; where the browser draws in software on the planner's "
        "cores, fewer leave it more replans",
    )
    handover_max_s: float = Field(
        gt=0,
        le=600,
        description="with --from-policy: the policy runs at most this long before the teacher takes over "
        "(default: the task's time limit)",
        json_schema_extra=SECONDS,
    )
    workers: int = Field(default=1, ge=1, description="processes (one per GPU), one dataset")
    max_episodes_without_success: int = Field(
        ge=1, description="stop when the teacher finishes this many episodes in a row without a success"
    )
    steps: int = Field(ge=1, description="train up to this many environment steps")
    train_steps: int = Field(
        ge=1, description="environment steps to train instead of the budget's; more than a finished run trains it on"
    )
    trials: int = Field(ge=1, description="search up to this many trials in all")
    replans: int = Field(ge=1, description="timed replans")
    updates: int = Field(ge=1, description="timed updates per precision")
    calls: int = Field(ge=1, description="timed step() calls")
    substeps: int = Field(ge=1, description="physics steps per call")
    worlds: int = Field(ge=1, description="world counts, comma-separated")
    seeds: int = Field(ge=1, description="training seeds per cell (the paper: 5)")
    widen_ranges: float = Field(
        default=1.0,
        gt=0,
        le=MAX_WIDEN_FACTOR,
        description="every start and randomisation range this many times as wide about its centre "
        "(after --task-config): episodes beyond the training ranges",
    )
