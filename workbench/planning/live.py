"""The interactive planning session behind the web page: one plant episode, planned live.

It holds no page: the page (`workbench.ui.app`) forwards widget edits to its public
methods (`set_weights`, `set_planner`, `set_goal`, `reset`, `pause`, `single_step`) and
draws the `Snapshot` it publishes; tests and benches drive it the same way without one.

Two threads, as on a robot: the executor steps the plant at 50 Hz of wall time, applying
the current plan's action for the current step, and the planner replans as fast as it
can. A replan takes time, so it does not start from the plant's state now but from the
state the plant will be in when the new plan takes over: the planner simulates the next
`lead` steps on a one-world predictor (the plant's model and object) under the plans the
executor will follow meanwhile (the current one, then any waiting) and plans from there;
the executor switches plans at that step. `lead` follows the measured replan time
(`pace`). When a replan takes longer than N_e steps, the plant slows down so that every
replan still covers N_e steps, as a synchronous loop would: running each plan for more
of its steps makes a worse teacher (box push at K=32: 100% in 2.8 s with 10 steps per
plan, 88% in 7.4 s with 20; docs/BENCHMARKS.md). With `keep_real_time` the plant waits
only for a replan longer than half a horizon: a plan runs on for up to that many steps
instead of the robot slowing down, the motion a machine too slow for the preset can show
at real time, at that cost. No plan acts on a stale state; the readout says how much
plant time one replan buys ("could run at") and how fast the plant runs.
Edits from the page (weights, planner settings, goal, reset) are queued and applied by
the planner thread before its next replan, so an edit never lands halfway through a
plan. A settings edit that rebuilds the sampler (K, T, N_c) swaps the sample worlds and
the planner together and drops the plans made with the old ones, so no replan, readout
or trace mixes two settings. The executor publishes an immutable `Snapshot` per step,
which the renderer reads without holding up either thread. `run_once` is the same work
done synchronously (single-stepping while paused, and the tests).

Adaptive K: on a slow machine the user's K may not plan fast enough for the plant to
keep real time. With `adaptive_samples` (on by default on the CPU backend) the planner
lowers K, within [MIN_ADAPTIVE_SAMPLES, the user's K], while a replan takes longer than
the plant can run on the current plan (`real_time_replan_s`), and raises it back when
there is room; the readout shows the K in use. A lower K that does not plan clearly
faster than the K above it (part of a replan does not shrink with K: per-step overhead,
the walking policy) goes back up and is not tried again until the settings change, since
a lower K makes a worse teacher (box push: K=8 took 5.6 s where K=32 took 2.8 s). The
user's settings (`config`, what a frozen preset records) keep the K the user set.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from costs.base import CostModel
from tasks.base import ContactMode, Task
from tasks.env import Env, StepResult
from tasks.robots.base import CONTROL_DT
from workbench.planning.assembly import assemble, sample_worlds
from workbench.planning.seeds import PREDICTOR_SEED_OFFSET
from workbench.planning.sim_spec import CPU_SIM, SimSpec
from workbench.planning.smpc import SMPC, PlannerConfig, Trace
from workbench.planning.tiling import share_objects

MODE_NAMES = {mode: mode.name.lower() for mode in ContactMode}
# How many executed steps the mode-switch warning looks back over.
MODE_WINDOW_STEPS = 50
# Adaptive K never goes below this (fewer samples barely explore), nor above the user's K.
MIN_ADAPTIVE_SAMPLES = 8
# Replans at one K before adaptive K judges it (the first replans after a rebuild are slow).
ADAPT_AFTER_REPLANS = 3
# Adaptive K lowers K when a replan takes more than this share of the plant time it buys,
# and raises it when the larger K is predicted to take less than the lower share.
ADAPT_SLOW_SHARE, ADAPT_FAST_SHARE = 1.0, 0.7
ADAPT_STEP = 1.4  # the factor K moves by
# A lower K is kept only if its replan takes at most this share of the K above it.
ADAPT_GAIN_SHARE = 0.85
# The most of a plan's horizon the plant runs on before the next plan takes over: the
# plan's far end was planned with the least look-ahead, so beyond this the plant slows.
MAX_LEAD_SHARE = 0.5
PACE_MARGIN = 1.1  # a replan is expected to take this much longer than the last one


@dataclass(frozen=True)
class PlanView:
    """The latest replan: what the executor follows and the page shows."""

    actions: torch.Tensor  # (T, d) the elite's actions, on the plant's device
    first_step: int  # the plant step it starts at (its start state is the plant's at that step)
    plan_ms: float
    samples_per_tile: int  # the K it was planned with
    execution_steps: int  # the N_e it was planned for
    term_costs: dict[str, float]
    costs: np.ndarray
    trace: Trace
    sample_modes: dict[str, float]


@dataclass(frozen=True)
class Snapshot:
    """What the page shows at one instant, all on the host."""

    qpos: np.ndarray  # (nq,) plant configuration
    goal: np.ndarray  # (3,)
    episode: int
    episode_time_s: float
    status: str
    plan_ms: float
    real_time_factor: float  # what the loop could run at: plant time / (plan + execute) time
    term_costs: dict[str, float]  # the elite's discounted cost per term, weighted
    total_cost: float
    costs: np.ndarray  # (K,) every rollout's cost (inf: invalid)
    trace: Trace | None  # tile 0's trace, on the host
    sample_modes: dict[str, float]  # share of this plan's rollouts by dominant contact mode
    executed_modes: dict[str, float]  # share of recent executed contact steps by mode
    mode_switch: str | None  # a warning when the executed behaviour changed mode
    object_size_scale: float = 1.0  # the episode's randomised object size (drawn to scale)
    plant_rate: float = 1.0  # how fast the plant runs now, as a fraction of real time
    outcomes: tuple[str, ...] = field(default=())
    samples_per_tile: int = 0  # the K of the plan shown (adaptive K may be below the user's)


class LivePlanner:
    def __init__(
        self,
        task: Task,
        cost: CostModel,
        config: PlannerConfig,
        sim: SimSpec = CPU_SIM,
        seed: int = 0,
        ghost_count: int = 3,
        realtime: bool = True,
        adaptive_samples: bool | None = None,
        keep_real_time: bool = False,
    ) -> None:
        """`task` (with its config), `cost` (with its weights) and `config`: what a preset
        holds, as the page loaded it. `keep_real_time`: the plant waits only for a replan
        longer than half a horizon (see the module's docstring for what it costs). `sim`:
        where it runs, and coarser sample worlds where asked, as PlanningLoop's (a faster
        page, a planning model that differs from the plant; see `SimSpec`).
        `adaptive_samples`: adapt K to keep the loop near real time (default: on for the
        CPU backend)."""
        self.task = task
        self.cost = cost
        self.sim = sim
        self.realtime = realtime
        self.keep_real_time = keep_real_time
        self.ghost_count = ghost_count
        self._seed = seed
        self.adaptive_samples = sim.backend == "mujoco" if adaptive_samples is None else adaptive_samples
        self.config = config  # the user's settings; the planner's own are smpc.config
        # Uncaptured: the executor steps the plant from its own thread.
        assembly = assemble(self.task, self.cost, self.config, sim=sim, seed=seed)
        self.plant, self.rollouts = assembly.plant, assembly.rollouts
        self.predictor = Env(
            self.task,
            sim.backend,
            nworld=1,
            seed=seed + PREDICTOR_SEED_OFFSET,
            device=sim.device,
            model=self.plant.model,
            compile_fused=sim.compile_step,
        )
        share_objects(self.plant, self.predictor, torch.arange(1), 1)  # the episode's true object
        # Neither needs observations (the page draws states); their torch parts are compiled
        # where `sim.compile_step` asks it.
        self._step_predictor = self.predictor.fused_step()
        self._step_plant = self.plant.fused_step()
        self.smpc: SMPC | None = None
        self._no_lower_than = 0  # adaptive K: a K below this planned no faster than this one
        self._install(assembly.smpc)
        self._episode_start = self.plant.get_state()
        self.episode = 0
        self._pending: deque[tuple[str | None, Callable[[], None]]] = deque()  # (what it sets, edit)
        self._lock = threading.Lock()  # guards the edit queue
        self._plant_lock = threading.Lock()  # the plant is shared by executor and planner
        self._plant_step = 0  # executed plant steps, over all episodes
        self._view: PlanView | None = None  # what the executor follows
        self._upcoming: list[PlanView] = []  # plans not yet followed, each taking over at its first_step
        self._lead = self.config.execution_steps  # plant steps a replan is expected to take
        self.step_period_s = CONTROL_DT  # the executor's tick: stretched when planning is slow
        self._episode_over = False
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self.paused = False
        self.idle = False  # nobody is watching: both loops rest (set by the page's server)
        self._single_steps = 0
        self._executed_modes: deque[int] = deque(maxlen=MODE_WINDOW_STEPS)
        self._outcomes: deque[str] = deque(maxlen=20)
        self.plans = 0
        self.snapshot: Snapshot | None = None
        self.error: str | None = None

    @property
    def executed_steps(self) -> int:
        """Plant steps executed so far, over all episodes: how fast the plant really ran."""
        return self._plant_step

    # --- building -----------------------------------------------------------------------
    def _build(self, config: PlannerConfig, keep_plans: bool = False) -> None:
        """Make `config` the planner's settings (planner thread only). The sample worlds and
        the planner are replaced together. A user's change of K, T, N_c or N_e drops the
        plans made under the old settings, so the next plan starts from the plant's state
        now; adaptive K keeps them (`keep_plans`: only K moved, and each plan is whole)."""
        previous = self.smpc
        structure = ("samples_per_tile", "horizon_steps", "control_points", "execution_steps")
        changed = previous is not None and any(getattr(previous.config, k) != getattr(config, k) for k in structure)
        if not keep_plans:  # the user's new settings: what adaptive K learnt no longer holds
            self._no_lower_than = 0
        if changed and not keep_plans:
            with self._plant_lock:
                self._view = None
                self._upcoming.clear()
        samples = config.samples_per_tile
        if self.rollouts.nworld != samples:
            self.rollouts = sample_worlds(self.task, self.plant, 1, samples, self.sim, self._seed)
            share_objects(self.plant, self.rollouts, torch.arange(1), samples)
        self._install(SMPC(config, self.rollouts, self.cost, tiles=1, seed=self._seed))

    def _install(self, smpc: SMPC) -> None:
        """Plan with `smpc` from the next replan on, continuing the previous warm start."""
        smpc.warm_start_shift = 0  # plan_now shifts by the steps that really passed
        previous = self.smpc
        if previous is not None and previous.warm_start.shape == smpc.warm_start.shape:
            smpc.warm_start.copy_(previous.warm_start)
        self.smpc = smpc
        self._replans_at_k = 0
        self._plan_s_at_k = 0.0  # smoothed replan time at the current K
        self._stepped_down_from: tuple[int, float] | None = None  # (K, its replan time), until judged

    def _adapt_samples(self, plan_s: float) -> None:
        """Adaptive K: move K towards what plans in real time, within [floor, user's K]."""
        config = self.smpc.config
        self._replans_at_k += 1
        if self._replans_at_k == 1:  # the first replan after a rebuild is slow: not counted
            return
        smoothing = 0.5 if self._replans_at_k > 2 else 1.0
        self._plan_s_at_k = (1 - smoothing) * self._plan_s_at_k + smoothing * plan_s
        ceiling = self.config.samples_per_tile
        floor = min(ceiling, MIN_ADAPTIVE_SAMPLES)
        if not self.adaptive_samples or self._replans_at_k < ADAPT_AFTER_REPLANS:
            return
        buys_s = real_time_replan_s(config, self.keep_real_time)
        k = config.samples_per_tile
        stepped_down, self._stepped_down_from = self._stepped_down_from, None
        if stepped_down is not None and self._plan_s_at_k > ADAPT_GAIN_SHARE * stepped_down[1]:
            self._no_lower_than = stepped_down[0]  # no clear gain: back up, and no lower again
            self._build(config.model_copy(update={"samples_per_tile": stepped_down[0]}), keep_plans=True)
            return
        if self._plan_s_at_k > ADAPT_SLOW_SHARE * buys_s and k > max(floor, self._no_lower_than):
            wanted = max(floor, self._no_lower_than, round(k / ADAPT_STEP))
            if wanted < k:
                plan_s = self._plan_s_at_k
                self._build(config.model_copy(update={"samples_per_tile": wanted}), keep_plans=True)
                self._stepped_down_from = (k, plan_s)  # judged once the lower K has been measured
            return
        if k < ceiling:
            larger = min(ceiling, math.ceil(k * ADAPT_STEP))
            # Replan time grows at most in proportion to K (part of it does not grow at all).
            wanted = larger if self._plan_s_at_k * larger / k < ADAPT_FAST_SHARE * buys_s else k
        else:
            wanted = k
        if wanted != k:
            self._build(config.model_copy(update={"samples_per_tile": wanted}), keep_plans=True)

    # --- edits from the page (any thread; applied at the next replan) ----------------------
    def _enqueue(self, edit: Callable[[], None], sets: str | None = None) -> None:
        """An edit that `sets` a whole value (all weights, the goal) replaces a queued one
        that sets the same: a slider dragged, or flooded, costs one edit per replan."""
        with self._lock:
            if sets is not None:
                self._pending = deque(item for item in self._pending if item[0] != sets)
            self._pending.append((sets, edit))

    def set_weights(self, weights: dict[str, float]) -> None:
        """Validated now (a bad value raises here, naming the field), applied at the next replan."""
        validated = type(self.cost)(**{**self.cost.model_dump(), **weights})
        self.cost = validated

        def apply() -> None:
            self.smpc.set_weights(validated.model_dump())

        self._enqueue(apply, sets="weights")

    def set_planner(self, **changes: object) -> None:
        """Validated now against the user's settings so far, applied at the next replan."""
        previous = self.config
        config = PlannerConfig(**{**previous.model_dump(), **changes})
        self.config = config

        def apply() -> None:
            planned = config
            if self.adaptive_samples and config.samples_per_tile == previous.samples_per_tile:
                adapted = min(self.smpc.config.samples_per_tile, config.samples_per_tile)  # K was not edited
                planned = config.model_copy(update={"samples_per_tile": adapted})
            self._build(planned)

        self._enqueue(apply)

    def set_adaptive_samples(self, enabled: bool) -> None:
        """Adaptive K on or off; off returns to the user's K at the next replan."""

        def apply() -> None:
            self.adaptive_samples = enabled
            if not enabled and self.smpc.config != self.config:
                self._build(self.config)

        self._enqueue(apply)

    def set_goal(self, position: tuple[float, float, float]) -> None:
        goal = torch.tensor(position, dtype=torch.float32)

        def apply() -> None:
            with self._plant_lock:
                self.plant.goal[0] = goal.to(self.plant.goal)

        self._enqueue(apply, sets="goal")

    def reset(self, randomize: bool) -> None:
        """Restart: the same episode again, or a newly sampled one (object, start, goal)."""
        self._enqueue(lambda: self._restart(randomize))

    def pause(self, paused: bool) -> None:
        self.paused = paused

    def set_idle(self, idle: bool) -> None:
        """Rest while no page is open (no CPU spent on plans nobody sees); the episode
        continues where it was when one opens."""
        self.idle = idle

    def single_step(self) -> None:
        """While paused, plan once and execute its N_e steps."""
        with self._lock:
            self._single_steps += 1

    def _apply_pending(self) -> None:
        with self._lock:
            edits = list(self._pending)
            self._pending.clear()
        for _, edit in edits:
            edit()

    # --- episodes -------------------------------------------------------------------------
    def _restart(self, randomize: bool) -> None:
        with self._plant_lock:
            if randomize:
                self.plant.reset()
                self._episode_start = self.plant.get_state()
            else:
                self.plant.set_state(self._episode_start)
            share_objects(self.plant, self.rollouts, torch.arange(1), self.rollouts.nworld)
            share_objects(self.plant, self.predictor, torch.arange(1), 1)
            self.smpc.reset_warm_start()
            self._executed_modes.clear()
            self._view = None  # planned for the old episode
            self._upcoming.clear()
            self._episode_over = False
            self.episode += 1

    # --- the two loops -----------------------------------------------------------------------
    def start(self) -> None:
        self._threads = [
            threading.Thread(target=self._guarded(self._plan_loop), name="live-planner", daemon=True),
            threading.Thread(target=self._guarded(self._execute_loop), name="live-executor", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    def stop(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=10)

    def _guarded(self, loop: Callable[[], None]) -> Callable[[], None]:
        def run() -> None:
            try:
                loop()
            except Exception as error:  # shown on the page; the server keeps serving
                self.error = f"planner stopped: {type(error).__name__}: {error}"
                self._stop.set()
                raise

        return run

    def _plan_loop(self) -> None:
        while not self._stop.is_set():
            if self.idle:
                self._apply_pending()
                time.sleep(0.05)
                continue
            if self.paused:
                with self._lock:
                    stepping = self._single_steps > 0
                    self._single_steps = max(0, self._single_steps - 1)
                if stepping:
                    self.run_once()
                else:
                    self._apply_pending()
                    time.sleep(0.02)
                continue
            self.plan_now()

    def _execute_loop(self) -> None:
        tick = time.perf_counter()
        while not self._stop.is_set():
            if not (self.paused or self.idle):
                self.execute_step()
            period = self.step_period_s
            tick = max(tick + period, time.perf_counter() - period)  # no catching up after a stall
            time.sleep(max(0.0, tick - time.perf_counter()))

    # --- the work ------------------------------------------------------------------------------
    def plan_now(self) -> PlanView:
        """Apply queued edits, then replan from the plant's current state."""
        self._apply_pending()
        if self._episode_over:
            self._restart(randomize=True)
        smpc = self.smpc
        config = smpc.config
        with self._plant_lock:
            state, now = self.plant.get_state(), self._plant_step
            schedule = [view for view in (self._view, *self._upcoming) if view is not None]
        current = schedule[-1] if schedule else None  # the plan the new one continues
        started = time.perf_counter()
        if current is None:  # a new episode: plan from the state now; the plant waits for it
            first = now
        else:  # never before the plan it continues (the lead may have shrunk since)
            first = max(now + self._lead, current.first_step)
            state = self._predict(state, schedule, now, first - now)
            smpc.advance_warm_start(first - current.first_step)
        plan = smpc.plan(state, ghost_steps=_ghost_steps(config.horizon_steps, self.ghost_count))
        plan_s = time.perf_counter() - started
        self.step_period_s, self._lead = pace(plan_s, config, self.keep_real_time)
        weights = smpc.weights.cpu()
        terms = (plan.term_costs[0, plan.elite[0]].cpu() * weights).tolist()
        trace = _to_host(plan.trace)
        view = PlanView(
            actions=plan.actions[0],
            first_step=first,
            plan_ms=1000 * plan_s,
            samples_per_tile=config.samples_per_tile,
            execution_steps=config.execution_steps,
            term_costs=dict(zip(type(self.cost).term_names(), terms, strict=True)),
            costs=plan.costs[0].cpu().numpy(),
            trace=trace,
            sample_modes=_shares(trace.modes[0].tolist()),
        )
        with self._plant_lock:
            if self._view is None:
                self._view = view
            else:  # a plan still waiting that this one starts before is superseded
                self._upcoming = [waiting for waiting in self._upcoming if waiting.first_step < view.first_step]
                self._upcoming.append(view)
        self.plans += 1
        self._adapt_samples(plan_s)
        return view

    def _predict(self, state: torch.Tensor, schedule: list[PlanView], now: int, steps: int) -> torch.Tensor:
        """The plant's state `steps` steps from `now`, simulated on the predictor under the
        plans the executor will follow at each of them (`schedule`: the one it follows now,
        then those waiting, each from its first step on)."""
        self.predictor.set_state(state)
        following, waiting = schedule[0], schedule[1:]
        for step in range(now, now + steps):
            while waiting and step >= waiting[0].first_step:
                following, waiting = waiting[0], waiting[1:]
            self._step_predictor(_action_at(following, step)[None])
        return self.predictor.get_state()

    def execute_step(self) -> Snapshot | None:
        """One 50 Hz plant step with the latest plan's action for this step."""
        with self._plant_lock:
            while self._upcoming and self._plant_step >= self._upcoming[0].first_step:
                self._view = self._upcoming.pop(0)
            view = self._view
            if view is None or self._episode_over:
                return None
            result = self._step_plant(_action_at(view, self._plant_step)[None])
            self._plant_step += 1
            mode = int(result.contact_mode[0])
            if mode:
                self._executed_modes.append(mode)
            time_s = float(self.plant.steps[0]) * CONTROL_DT
            status = _status(result, time_s)
            if bool(result.terminated[0] | result.truncated[0]):
                self._outcomes.append(f"episode {self.episode}: {status}")
                self._episode_over = True  # the planner thread starts the next one
            self.snapshot = Snapshot(
                qpos=self.plant.sim.qpos[0].double().cpu().numpy().copy(),  # a view of the live state on the CPU
                goal=self.plant.goal[0].cpu().numpy(),
                episode=self.episode,
                episode_time_s=time_s,
                status=status,
                plan_ms=view.plan_ms,
                real_time_factor=view.execution_steps * CONTROL_DT / max(view.plan_ms / 1000, 1e-9),
                term_costs=view.term_costs,
                total_cost=float(sum(view.term_costs.values())),
                costs=view.costs,
                trace=view.trace,
                sample_modes=view.sample_modes,
                executed_modes=_shares(list(self._executed_modes)),
                mode_switch=_mode_switch(list(self._executed_modes)),
                object_size_scale=float(self.plant.scales[0, 1]),
                plant_rate=CONTROL_DT / self.step_period_s,
                outcomes=tuple(self._outcomes),
                samples_per_tile=view.samples_per_tile,
            )
            return self.snapshot

    def run_once(self) -> Snapshot:
        """Synchronously: one replan, then its N_e steps (paced to real time if asked)."""
        view = self.plan_now()
        tick = time.perf_counter()
        for _ in range(view.execution_steps):
            self.execute_step()
            if self._episode_over:
                break
            if self.realtime:
                tick += CONTROL_DT
                time.sleep(max(0.0, tick - time.perf_counter()))
        return self.snapshot


def longest_lead(config: PlannerConfig, keep_real_time: bool = False) -> int:
    """The most plant steps a plan is followed for before the next takes over: N_e, or
    with `keep_real_time` up to MAX_LEAD_SHARE of the horizon."""
    if not keep_real_time:
        return config.execution_steps
    return max(config.execution_steps, int(MAX_LEAD_SHARE * config.horizon_steps))


def real_time_replan_s(config: PlannerConfig, keep_real_time: bool = False) -> float:
    """The longest replan the plant keeps real time through (with `pace`'s margin)."""
    return longest_lead(config, keep_real_time) * CONTROL_DT / PACE_MARGIN


def pace(plan_s: float, config: PlannerConfig, keep_real_time: bool = False) -> tuple[float, int]:
    """(the plant's tick, the lead in plant steps) for the next replan, given this one took
    `plan_s`, with PACE_MARGIN. The tick is CONTROL_DT (real time) while a replan takes
    at most `longest_lead` steps; the lead is as many steps as the replan takes, so the
    new plan takes over where the plant will be. Past that the tick stretches so that a
    replan still takes that many plant steps: no plan is followed for longer."""
    budget_steps = PACE_MARGIN * plan_s / CONTROL_DT
    max_lead = longest_lead(config, keep_real_time)
    stretch = max(1.0, budget_steps / max_lead)
    return CONTROL_DT * stretch, max(1, min(max_lead, math.ceil(budget_steps / stretch - 1e-9)))


def _action_at(view: PlanView, step: int) -> torch.Tensor:
    """The plan's action for a plant step; past its horizon, hold the command (zero delta)."""
    index = step - view.first_step
    return view.actions[index] if 0 <= index < len(view.actions) else torch.zeros_like(view.actions[0])


def _ghost_steps(horizon: int, count: int) -> tuple[int, ...]:
    """Evenly spread future steps for the elite's ghosts, the last at the horizon's end."""
    if count < 1:
        return ()
    return tuple(sorted({max(0, round(horizon * (i + 1) / count) - 1) for i in range(count)}))


def _to_host(trace: Trace) -> Trace:
    return Trace(
        point_names=trace.point_names,
        points=trace.points[:1].cpu(),
        modes=trace.modes[:1].cpu(),
        ghost_steps=trace.ghost_steps,
        ghost_qpos=trace.ghost_qpos[:1].double().cpu(),
    )


def _shares(modes: list[int]) -> dict[str, float]:
    """Share of each contact mode among entries that touch (NONE counts separately)."""
    touching = [mode for mode in modes if mode]
    shares = {MODE_NAMES[mode]: touching.count(mode) / len(touching) if touching else 0.0 for mode in ContactMode}
    shares["none"] = (len(modes) - len(touching)) / len(modes) if modes else 0.0
    return shares


def _mode_switch(modes: list[int]) -> str | None:
    """Warn when the recent executed contacts use more than one mode: the paper shows that
    multi-modal expert data makes the learner fail."""
    used = sorted(set(modes))
    if len(used) > 1:
        names = ", ".join(MODE_NAMES[ContactMode(mode)] for mode in used)
        return f"executed contacts switch between modes ({names}) within the last {MODE_WINDOW_STEPS} steps"
    return None


def _status(result: StepResult, time_s: float) -> str:
    if bool(result.success[0]):
        return f"success at {time_s:.2f} s"
    if bool(result.crashed[0]):
        return f"crashed at {time_s:.2f} s"
    if bool(result.truncated[0]):
        return f"time limit at {time_s:.2f} s"
    return "planning"
