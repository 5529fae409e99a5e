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
only in `update`, each a class of `workbench.planning.optimizers` with its own settings.
Every rule commits the best *simulated* rollout; CEM and MPPI move the warm start to
their elite mean / weighted mean.

A rollout that goes non-finite, unstable or overflows its contact buffers gets infinite
cost, is counted, and is never chosen (unless every rollout of its tile is invalid: then
the tile's `Plan.costs` of the elite is infinite, and a caller must not trust its steps).
Weights are read from `weights`, a tensor updated in place: an edit takes effect at the
next plan, with nothing rebuilt. Weights only scale the per-term costs after the
rollout, so the captured control step (the simulator's `capture`: one CUDA graph of
policy, physics and cost terms) never changes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import torch
from pydantic import BaseModel, Field, model_validator

from costs.base import CostModel
from tasks.base import ContactMode
from tasks.env import Env, StepResult
from tasks.memory import require_memory
from tasks.strict import StrictModel
from workbench.planning.optimizers import DEFAULT_OPTIMIZER, OPTIMIZERS, OptimizerConfig, make_optimizer
from workbench.planning.splines import Spline

# Rollout steps one replan may simulate (K x T). The paper's 256 x 50 is 12,800; past this a
# replan takes tens of seconds on a CPU, which is no longer model-predictive control.
MAX_STEPS_PER_REPLAN = 2**22


class PlannerConfig(StrictModel):
    """Table 3 of the paper, as defaults."""

    samples_per_tile: int = Field(default=256, ge=1, le=65536, description="K: rollouts per problem")
    horizon_steps: int = Field(default=50, ge=2, le=1000, description="T: planning horizon (50 Hz steps)")
    control_points: int = Field(default=10, ge=2, le=100, description="N_c: spline knots over the horizon")
    execution_steps: int = Field(default=10, ge=1, le=1000, description="N_e: steps executed per replan")
    gamma: float = Field(default=0.99, gt=0, le=1, description="discount of future costs")
    sigma_min: float = Field(default=0.5, ge=0, le=2, description="smallest sampling noise (action units)")
    sigma_max: float = Field(default=1.0, ge=0, le=2, description="largest sampling noise (action units)")
    optimizer: OptimizerConfig = Field(
        default=OPTIMIZERS[DEFAULT_OPTIMIZER].Config(),
        description=f'update rule and its settings: {{"name": one of {", ".join(OPTIMIZERS)}, ...}}',
    )

    @model_validator(mode="before")
    @classmethod
    def _nested_optimizer(cls, data: Any) -> Any:
        """Only today's nested form (old files are rewritten as they are read, by
        `workbench.migration`): a plain name is refused here with what to write."""
        chosen = data.get("optimizer") if isinstance(data, dict) else None
        names = ", ".join(OPTIMIZERS)
        if chosen is not None and not isinstance(chosen, dict | BaseModel):
            raise ValueError(f'planner.optimizer={chosen!r} must be {{"name": one of {names}, its settings}}')
        if isinstance(chosen, dict) and chosen.get("name") not in OPTIMIZERS:
            raise ValueError(f"planner.optimizer.name={chosen.get('name')!r} must be one of {names}")
        return data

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
        steps = self.samples_per_tile * self.horizon_steps
        if steps > MAX_STEPS_PER_REPLAN:
            raise ValueError(
                f"planner.samples_per_tile x planner.horizon_steps (K x T = {self.samples_per_tile} x "
                f"{self.horizon_steps} = {steps:,}) must be <= {MAX_STEPS_PER_REPLAN:,} rollout steps per replan"
            )
        return self

    def buffer_bytes(self, tiles: int, action_size: int) -> int:
        """What one planner holds that grows with M x K x T: the sampled, clamped and stored
        action sequences (float32), about four copies. The worlds themselves are the simulator's."""
        return 4 * 4 * tiles * self.samples_per_tile * self.horizon_steps * action_size


@dataclass(frozen=True)
class Plan:
    """One replan's outcome, per tile unless said otherwise."""

    elite: torch.Tensor  # (M,) index of the committed sample within its tile
    actions: torch.Tensor  # (M, T, d) the elite's action sequence
    costs: torch.Tensor  # (M, K) discounted total cost of every rollout (inf: invalid)
    term_costs: torch.Tensor  # (M, K, nterms) discounted cost per term
    state_after_execution: torch.Tensor  # (M, S) elite world state after N_e steps
    invalid: int  # rollouts discarded (non-finite, unstable or buffer overflow), all tiles
    seconds: float  # wall time of the call
    executed: dict[str, torch.Tensor] | None = None  # (M, N_e, ...) elite steps, if recorded
    trace: Trace | None = None  # for drawing, if asked


@dataclass(frozen=True)
class Trace:
    """What the workbench draws of one replan: every rollout's key-point paths and contact
    mode, and the elite's configuration at a few future steps (its ghosts)."""

    point_names: tuple[str, ...]  # the scene's position sensors: base, hands, objects
    points: torch.Tensor  # (M, K, T, P, 3) world positions after each step
    modes: torch.Tensor  # (M, K) the rollout's most frequent contact mode (NONE if it never touched)
    ghost_steps: tuple[int, ...]
    ghost_qpos: torch.Tensor  # (M, G, nq) the elite's qpos after each ghost step


class SMPC:
    def __init__(
        self, config: PlannerConfig, env: Env, cost: CostModel, tiles: int = 1, seed: int = 0, capture: bool = True
    ) -> None:
        """`capture=False` runs the control step eagerly even where the backend could record
        it (CUDA) or compile it (`SimSpec.compile_step`): the baseline that shows what
        either buys."""
        if env.nworld != tiles * config.samples_per_tile:
            raise ValueError(
                f"planner env has {env.nworld} worlds; tiles x samples_per_tile = "
                f"{tiles} x {config.samples_per_tile} = {tiles * config.samples_per_tile}"
            )
        require_memory(
            config.buffer_bytes(tiles, env.action_size),
            env.device,
            f"the planner's action buffers (M x K x T = {tiles} x {config.samples_per_tile} x {config.horizon_steps})",
        )
        self.config = config
        self.optimizer = make_optimizer(config.optimizer)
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
        # Fixed buffers of the (captured) control step; see _control_step.
        worlds, nterms = tiles * k, len(self.weights)
        self._actions = torch.zeros(worlds, config.horizon_steps, size, device=self.device)
        self._step_index = torch.zeros(1, dtype=torch.long, device=self.device)
        self._term_costs = torch.zeros(worlds, nterms, device=self.device)
        self._tail = torch.zeros(worlds, nterms, device=self.device)  # a finished rollout's cost per step
        self._alive = torch.ones(worlds, dtype=torch.bool, device=self.device)
        self._invalid = torch.zeros(worlds, dtype=torch.bool, device=self.device)
        self._rollout_step: Callable[[], tuple[StepResult, torch.Tensor]] | None = None
        self.capture = capture
        fuse = env.sim.fused if capture else _as_is
        self._before_physics, self._after_physics = fuse(self._command), fuse(self._judge)
        # Steps the warm start moves forward after each plan: the N_e steps a synchronous
        # caller executes. An asynchronous caller sets 0 and calls advance_warm_start with
        # the steps that really passed.
        self.warm_start_shift = config.execution_steps

    # --- live settings ------------------------------------------------------------------
    def set_weights(self, weights: dict[str, float]) -> None:
        """Change cost weights in place (validated against the model's bounds)."""
        validated = type(self.cost)(**{**self.cost.model_dump(), **weights})
        self.cost = validated
        self.weights.copy_(validated.weights_tensor(self.device))

    def advance_warm_start(self, steps: int) -> None:
        """Move every tile's warm start `steps` control steps forward in time."""
        if steps > 0:
            self.warm_start = self.spline.shifted_knots(self.warm_start, steps).clamp(-1, 1)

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
    def plan(self, tile_states: torch.Tensor, record: bool = False, ghost_steps: tuple[int, ...] | None = None) -> Plan:
        """Plan from `tile_states` (M, S), as given by `Env.get_state` of the problems.

        With `record`, the first N_e steps of every rollout are observed and kept, and the
        elite's are returned in `Plan.executed`: the transitions a tiled collector commits.
        With `ghost_steps` (step indices in [0, T)), `Plan.trace` holds what the UI draws."""
        started = time.perf_counter()
        config, env = self.config, self.env
        m, k, horizon = self.tiles, config.samples_per_tile, config.horizon_steps
        if self._rollout_step is None:
            self._rollout_step = env.sim.capture(self._control_step) if self.capture else self._control_step
        env.sim.clear_overflow()  # before set_state: a bad start state is flagged as it is loaded
        env.set_state(tile_states.repeat_interleave(k, dim=0))
        knots = self.sample_knots()
        actions = self.spline.actions(knots).clamp(-1.0, 1.0)  # (M, K, T, d)
        self._actions.copy_(actions.reshape(m * k, horizon, -1))
        self._step_index.zero_()
        self._term_costs.zero_()
        self._alive.fill_(True)
        self._invalid.zero_()
        self._tail.zero_()
        state_after = None
        recorded: list[tuple[StepResult, torch.Tensor, torch.Tensor]] = []
        tracer = _Tracer(env, horizon, ghost_steps) if ghost_steps is not None else None
        for t in range(horizon):
            result, terms = self._rollout_step()
            if tracer is not None:
                tracer.observe(t, result)
            if record and t < config.execution_steps:
                actor, critic = env.observe()
                result = replace(result.clone(), actor_obs=actor, critic_obs=critic)
                recorded.append((result, terms @ self.weights, env.sim.qpos.float().clone()))
            if t == config.execution_steps - 1:
                state_after = env.get_state()
        invalid = self._invalid | env.sim.overflow() | env.sim.unstable()
        costs = self._term_costs @ self.weights
        costs = torch.where(invalid, torch.full_like(costs, float("inf")), costs).reshape(m, k)
        elite = torch.argmin(costs, dim=1)
        rows = torch.arange(m, device=self.device)
        self.warm_start = self.spline.shifted_knots(self.update(knots, costs), self.warm_start_shift).clamp(-1, 1)
        chosen = rows * k + elite
        executed = _elite_steps(recorded, chosen) if record else None
        trace = tracer.finish(m, k, chosen) if tracer is not None else None
        return Plan(
            elite=elite,
            actions=actions[rows, elite],
            costs=costs,
            term_costs=self._term_costs.reshape(m, k, -1).clone(),
            state_after_execution=state_after[chosen],
            invalid=int(invalid.sum()),
            seconds=time.perf_counter() - started,
            executed=executed,
            trace=trace,
        )

    def _control_step(self) -> tuple[StepResult, torch.Tensor]:
        """One control step of every rollout: policy, physics, task judgement, cost terms.

        On CUDA this is captured once and replayed, so it reads its action and step index
        from fixed buffers, updates the running costs in place, and never asks the host.
        Its torch parts either side of the physics are `Simulator.fused` (compiled on the
        CPU where asked)."""
        self._before_physics()
        self.env.sim.step(self.env.physics_substeps)
        return self._after_physics()

    def _command(self) -> None:
        """The step's action from the fixed buffers, through the walking policy."""
        self.env.command(self._actions.index_select(1, self._step_index).squeeze(1))

    def _judge(self) -> tuple[StepResult, torch.Tensor]:
        """The task's judgement and the cost terms of the new state, into the running costs."""
        env = self.env
        result = env.judge(observe=False)
        terms = self.cost.terms(env)
        alive = self._alive
        self._invalid |= alive & ~torch.isfinite(terms).all(dim=1)
        step_cost = torch.where(alive[:, None], terms, self._tail)
        discount = self.discount.index_select(0, self._step_index)
        self._term_costs += discount * torch.nan_to_num(step_cost, nan=0.0, posinf=0.0, neginf=0.0)
        # Success is free from then on; a crash keeps costing what it cost at the crash,
        # so that crashing is never a shortcut.
        crashed_now = alive & result.crashed & ~result.success
        self._tail.copy_(torch.where(crashed_now[:, None], terms, self._tail))
        alive &= ~result.terminated
        self._step_index += 1
        return result, terms

    def update(self, knots: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
        """The next mean knots (M, N_c, d) from samples and costs: the optimizer's one job."""
        return self.optimizer.update(knots, costs)


class _Tracer:
    """Collects a Trace step by step, outside the captured control step."""

    def __init__(self, env: Env, horizon: int, ghost_steps: tuple[int, ...]) -> None:
        if any(not 0 <= step < horizon for step in ghost_steps):
            raise ValueError(f"ghost_steps {ghost_steps} must lie in [0, {horizon})")
        self.env = env
        self.names = env.position_sensors()
        self.ghost_steps = tuple(ghost_steps)
        self.points = torch.zeros(env.nworld, horizon, len(self.names), 3, device=env.device)
        self.mode_counts = torch.zeros(env.nworld, len(ContactMode), dtype=torch.long, device=env.device)
        self.ghosts: list[torch.Tensor] = []

    def observe(self, t: int, result: StepResult) -> None:
        for index, name in enumerate(self.names):
            self.points[:, t, index] = self.env.sensor(name)
        self.mode_counts.scatter_add_(1, result.contact_mode[:, None], torch.ones_like(result.contact_mode[:, None]))
        if t in self.ghost_steps:
            self.ghosts.append(self.env.sim.qpos.float().clone())

    def finish(self, tiles: int, samples: int, chosen: torch.Tensor) -> Trace:
        touching = self.mode_counts[:, 1:]
        modes = torch.where(touching.sum(dim=1) > 0, touching.argmax(dim=1) + 1, 0)
        ghosts = torch.stack([qpos[chosen] for qpos in self.ghosts], dim=1) if self.ghosts else None
        return Trace(
            point_names=self.names,
            points=self.points.reshape(tiles, samples, *self.points.shape[1:]),
            modes=modes.reshape(tiles, samples),
            ghost_steps=self.ghost_steps,
            ghost_qpos=ghosts if ghosts is not None else torch.zeros(tiles, 0, self.env.model.nq),
        )


def _elite_steps(recorded: list[tuple[StepResult, torch.Tensor, torch.Tensor]], chosen: torch.Tensor) -> dict:
    """Stack the elite worlds' recorded steps: name -> (M, N_e, ...)."""
    fields = ("actor_obs", "critic_obs", "reward", "success", "terminated", "truncated", "crashed", "contact_mode")
    steps = {name: torch.stack([getattr(r, name)[chosen] for r, _, _ in recorded], dim=1) for name in fields}
    steps["smpc_cost"] = torch.stack([cost[chosen] for _, cost, _ in recorded], dim=1)
    steps["qpos"] = torch.stack([qpos[chosen] for _, _, qpos in recorded], dim=1)
    return steps


def _as_is(work: Callable[..., Any]) -> Callable[..., Any]:
    """The eager baseline's form of a step part (`capture=False`): as it is."""
    return work
