"""Sampling-based MPC (the paper's Appendix C), tiled: M independent problems of K samples.

One `plan` call: every tile's start state is broadcast to its K sample worlds; K spline
action sequences are sampled around the tile's warm start (sample 0 is the warm start
itself, the others add noise whose scale runs from sigma_min to sigma_max); all M*K
worlds simulate the horizon T through the task's own step (delta action -> frozen
low-level policy -> physics); each rollout's discounted dense cost picks the elite per
tile; the update rule sets the next warm start, shifted forward by the N_e steps that
will be executed. The state after N_e steps of every rollout is kept, so a caller can
commit the elite's first N_e steps without simulating them again (tiled collection).

PS (predictive sampling, the paper's choice), CEM and MPPI share all of this and differ
only in `update`. Every rule commits the best *simulated* rollout; CEM and MPPI move
the warm start to their elite mean / weighted mean.

A rollout that goes non-finite or overflows its contact buffers gets infinite cost, is
counted, and is never chosen. Weights are read from `weights`, a tensor updated in
place: an edit takes effect at the next plan, with nothing rebuilt.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import torch
from pydantic import BaseModel, ConfigDict, Field, model_validator

from costs.base import CostModel
from tasks.env import Env, StepResult
from workbench.splines import Spline

Optimizer = Literal["ps", "cem", "mppi"]


class PlannerConfig(BaseModel):
    """Table 3 of the paper, as defaults."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    samples_per_tile: int = Field(default=256, ge=1, le=65536, description="K: rollouts per problem")
    horizon_steps: int = Field(default=50, ge=2, le=1000, description="T: planning horizon (50 Hz steps)")
    control_points: int = Field(default=10, ge=2, le=100, description="N_c: spline knots over the horizon")
    execution_steps: int = Field(default=10, ge=1, le=1000, description="N_e: steps executed per replan")
    gamma: float = Field(default=0.99, gt=0, le=1, description="discount of future costs")
    sigma_min: float = Field(default=0.5, ge=0, le=2, description="smallest sampling noise (action units)")
    sigma_max: float = Field(default=1.0, ge=0, le=2, description="largest sampling noise (action units)")
    optimizer: Optimizer = Field(default="ps", description="update rule: ps, cem or mppi")
    cem_elite_fraction: float = Field(default=0.1, gt=0, le=1, description="CEM: share of samples averaged")
    mppi_temperature: float = Field(default=0.1, gt=0, le=100, description="MPPI: softmax temperature on cost")

    @model_validator(mode="after")
    def _consistent(self) -> PlannerConfig:
        if self.execution_steps > self.horizon_steps:
            raise ValueError(
                f"planner.execution_steps (N_e={self.execution_steps}) must be <= "
                f"planner.horizon_steps (T={self.horizon_steps})"
            )
        if self.control_points > self.horizon_steps:
            raise ValueError(
                f"planner.control_points (N_c={self.control_points}) must be <= "
                f"planner.horizon_steps (T={self.horizon_steps})"
            )
        if self.sigma_min > self.sigma_max:
            raise ValueError(f"planner.sigma_min={self.sigma_min} must be <= planner.sigma_max={self.sigma_max}")
        return self


@dataclass(frozen=True)
class Plan:
    """One replan's outcome, per tile unless said otherwise."""

    elite: torch.Tensor  # (M,) index of the committed sample within its tile
    actions: torch.Tensor  # (M, T, d) the elite's action sequence
    costs: torch.Tensor  # (M, K) discounted total cost of every rollout (inf: invalid)
    term_costs: torch.Tensor  # (M, K, nterms) discounted cost per term
    state_after_execution: torch.Tensor  # (M, S) elite world state after N_e steps
    invalid: int  # rollouts discarded (non-finite or buffer overflow), all tiles
    seconds: float  # wall time of the call
    executed: dict[str, torch.Tensor] | None = None  # (M, N_e, ...) elite steps, if recorded


class SMPC:
    def __init__(self, config: PlannerConfig, env: Env, cost: CostModel, tiles: int = 1, seed: int = 0) -> None:
        if env.nworld != tiles * config.samples_per_tile:
            raise ValueError(
                f"planner env has {env.nworld} worlds; tiles x samples_per_tile = "
                f"{tiles} x {config.samples_per_tile} = {tiles * config.samples_per_tile}"
            )
        self.config = config
        self.env = env
        self.cost = cost
        self.tiles = tiles
        self.device = env.device
        self.weights = cost.weights_tensor(self.device)
        self.spline = Spline(config.horizon_steps, config.control_points, self.device)
        self.generator = torch.Generator(device="cpu").manual_seed(seed)
        size = env.action_size
        self.warm_start = torch.zeros(tiles, config.control_points, size, device=self.device)
        k = config.samples_per_tile
        sigma = torch.linspace(config.sigma_min, config.sigma_max, max(k - 1, 1), device=self.device)
        self.sigma = torch.cat([torch.zeros(1, device=self.device), sigma])[:k]  # sample 0: the warm start
        self.discount = config.gamma ** torch.arange(config.horizon_steps, device=self.device, dtype=torch.float32)

    # --- live settings ------------------------------------------------------------------
    def set_weights(self, weights: dict[str, float]) -> None:
        """Change cost weights in place (validated against the model's bounds)."""
        validated = type(self.cost)(**{**self.cost.model_dump(), **weights})
        self.cost = validated
        self.weights.copy_(validated.weights_tensor(self.device))

    def reset_warm_start(self, tiles: torch.Tensor | None = None) -> None:
        """Forget the warm start of tiles whose problem changed (new episode, moved goal)."""
        if tiles is None:
            self.warm_start.zero_()
        else:
            self.warm_start[tiles] = 0.0

    # --- one replan -----------------------------------------------------------------------
    def sample_knots(self) -> torch.Tensor:
        k = self.config.samples_per_tile
        shape = (self.tiles, k, *self.warm_start.shape[1:])
        noise = torch.randn(shape, generator=self.generator).to(self.device)
        knots = self.warm_start[:, None] + self.sigma[None, :, None, None] * noise
        return knots.clamp(-1.0, 1.0)

    @torch.no_grad()
    def plan(self, tile_states: torch.Tensor, record: bool = False) -> Plan:
        """Plan from `tile_states` (M, S), as given by `Env.get_state` of the problems.

        With `record`, the first N_e steps of every rollout are observed and kept, and the
        elite's are returned in `Plan.executed`: the transitions a tiled collector commits."""
        started = time.perf_counter()
        config, env = self.config, self.env
        m, k, horizon = self.tiles, config.samples_per_tile, config.horizon_steps
        env.set_state(tile_states.repeat_interleave(k, dim=0))
        knots = self.sample_knots()
        actions = self.spline.actions(knots).clamp(-1.0, 1.0)  # (M, K, T, d)
        flat_actions = actions.reshape(m * k, horizon, -1)
        nterms = len(self.weights)
        term_costs = torch.zeros(m * k, nterms, device=self.device)
        alive = torch.ones(m * k, dtype=torch.bool, device=self.device)
        invalid = torch.zeros(m * k, dtype=torch.bool, device=self.device)
        env.sim.clear_overflow()
        tail = torch.zeros_like(term_costs)  # what a finished rollout pays per remaining step
        state_after = None
        recorded: list[tuple[StepResult, torch.Tensor, torch.Tensor]] = []
        for t in range(horizon):
            observing = record and t < config.execution_steps
            result = env.step(flat_actions[:, t], observe=observing)
            terms = self.cost.terms(env)
            if observing:
                recorded.append((result, terms @ self.weights, env.sim.qpos.float().clone()))
            invalid |= alive & ~torch.isfinite(terms).all(dim=1)
            step_cost = torch.where(alive[:, None], terms, tail)
            term_costs += self.discount[t] * torch.nan_to_num(step_cost, nan=0.0, posinf=0.0, neginf=0.0)
            # Success is free from then on; a crash keeps costing what it cost at the crash,
            # so that crashing is never a shortcut.
            crashed_now = alive & result.crashed & ~result.success
            tail = torch.where(crashed_now[:, None], terms, tail)
            alive &= ~result.terminated
            if t == config.execution_steps - 1:
                state_after = env.get_state()
        invalid |= env.sim.overflow()
        costs = term_costs @ self.weights
        costs = torch.where(invalid, torch.full_like(costs, float("inf")), costs).reshape(m, k)
        elite = torch.argmin(costs, dim=1)
        rows = torch.arange(m, device=self.device)
        self.warm_start = self.spline.shifted_knots(self.update(knots, costs), config.execution_steps).clamp(-1, 1)
        chosen = rows * k + elite
        executed = _elite_steps(recorded, chosen) if record else None
        return Plan(
            elite=elite,
            actions=actions[rows, elite],
            costs=costs,
            term_costs=term_costs.reshape(m, k, nterms),
            state_after_execution=state_after[chosen],
            invalid=int(invalid.sum()),
            seconds=time.perf_counter() - started,
            executed=executed,
        )

    def update(self, knots: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
        """The optimizer's one job: the next mean knots (M, N_c, d) from samples and costs."""
        rows = torch.arange(self.tiles, device=self.device)
        if self.config.optimizer == "ps":
            return knots[rows, torch.argmin(costs, dim=1)]
        finite = torch.isfinite(costs)
        if self.config.optimizer == "cem":
            count = max(1, round(self.config.cem_elite_fraction * self.config.samples_per_tile))
            best = torch.topk(-torch.where(finite, costs, torch.full_like(costs, 1e30)), count, dim=1).indices
            return knots[rows[:, None], best].mean(dim=1)
        shifted = costs - torch.where(finite, costs, torch.full_like(costs, 1e30)).min(dim=1, keepdim=True).values
        weights = torch.softmax(-shifted / self.config.mppi_temperature, dim=1)
        weights = torch.where(finite, weights, torch.zeros_like(weights))
        weights = weights / weights.sum(dim=1, keepdim=True).clamp_min(1e-12)
        return torch.einsum("mk,mkcd->mcd", weights, knots)


def _elite_steps(recorded: list[tuple[StepResult, torch.Tensor, torch.Tensor]], chosen: torch.Tensor) -> dict:
    """Stack the elite worlds' recorded steps: name -> (M, N_e, ...)."""
    fields = ("actor_obs", "critic_obs", "reward", "success", "terminated", "truncated", "crashed", "contact_mode")
    steps = {name: torch.stack([getattr(r, name)[chosen] for r, _, _ in recorded], dim=1) for name in fields}
    steps["smpc_cost"] = torch.stack([cost[chosen] for _, cost, _ in recorded], dim=1)
    steps["qpos"] = torch.stack([qpos[chosen] for _, _, qpos in recorded], dim=1)
    return steps
