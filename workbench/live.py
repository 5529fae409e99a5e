"""The interactive planning session behind the web page: one plant episode, planned live.

A background thread replans and executes N_e steps at a time, paced to real time so the
page shows true motion; the readouts say how much faster the loop could run. Edits from
the page (weights, planner settings, goal, reset, pause) are queued and applied at the
top of the next replan, so an edit never lands halfway through a plan. After every
executed step the thread publishes an immutable `Snapshot`, which the renderer reads
without holding up the planner.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from costs.registry import cost_model
from tasks.base import ContactMode
from tasks.env import Env, StepResult
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from tasks.sim import Backend
from workbench.presets import Preset
from workbench.smpc import SMPC, PlannerConfig, Trace
from workbench.tiling import share_objects

MODE_NAMES = {mode: mode.name.lower() for mode in ContactMode}
# How many executed steps the mode-switch warning looks back over.
MODE_WINDOW_STEPS = 50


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
    outcomes: tuple[str, ...] = field(default=())


class LivePlanner:
    def __init__(
        self,
        preset: Preset,
        backend: Backend = "mujoco",
        seed: int = 0,
        ghost_count: int = 3,
        realtime: bool = True,
    ) -> None:
        self.preset = preset
        self.task = make_task(preset.task, preset.task_config)
        self.cost = cost_model(preset.task, preset.weights)
        self.backend = backend
        self.realtime = realtime
        self.ghost_count = ghost_count
        self.plant = Env(self.task, backend, nworld=1, seed=seed)
        self._seed = seed
        self.config = preset.planner
        self.rollouts: Env | None = None
        self.smpc: SMPC | None = None
        self._build(self.config)
        self._episode_start = self.plant.get_state()
        self.episode = 0
        self._pending: deque[Callable[[], None]] = deque()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.paused = False
        self._single_steps = 0
        self._executed_modes: deque[int] = deque(maxlen=MODE_WINDOW_STEPS)
        self._outcomes: deque[str] = deque(maxlen=20)
        self.plans = 0
        self.snapshot: Snapshot | None = None
        self.error: str | None = None

    # --- building -----------------------------------------------------------------------
    def _build(self, config: PlannerConfig) -> None:
        samples = config.samples_per_tile
        if self.rollouts is None or self.rollouts.nworld != samples:
            self.rollouts = Env(self.task, self.backend, nworld=samples, seed=self._seed + 1, model=self.plant.model)
            share_objects(self.plant, self.rollouts, torch.arange(1), samples)
        previous = self.smpc
        self.smpc = SMPC(config, self.rollouts, self.cost, tiles=1, seed=self._seed)
        if previous is not None and previous.warm_start.shape == self.smpc.warm_start.shape:
            self.smpc.warm_start.copy_(previous.warm_start)
        self.config = config

    # --- edits from the page (any thread; applied at the next replan) ----------------------
    def _enqueue(self, edit: Callable[[], None]) -> None:
        with self._lock:
            self._pending.append(edit)

    def set_weights(self, weights: dict[str, float]) -> None:
        """Validated now (a bad value raises here, naming the field), applied at the next replan."""
        validated = type(self.cost)(**{**self.cost.model_dump(), **weights})
        self.cost = validated

        def apply() -> None:
            self.smpc.set_weights(validated.model_dump())

        self._enqueue(apply)

    def set_planner(self, **changes: object) -> None:
        config = PlannerConfig(**{**self.config.model_dump(), **changes})
        self.config = config
        self._enqueue(lambda: self._build(config))

    def set_goal(self, position: tuple[float, float, float]) -> None:
        goal = torch.tensor(position, dtype=torch.float32)

        def apply() -> None:
            self.plant.goal[0] = goal.to(self.plant.goal)

        self._enqueue(apply)

    def reset(self, randomize: bool) -> None:
        """Restart: the same episode again, or a newly sampled one (object, start, goal)."""
        self._enqueue(lambda: self._restart(randomize))

    def pause(self, paused: bool) -> None:
        self.paused = paused

    def single_step(self) -> None:
        """While paused, plan once and execute its N_e steps."""
        with self._lock:
            self._single_steps += 1

    def _apply_pending(self) -> None:
        with self._lock:
            edits = list(self._pending)
            self._pending.clear()
        for edit in edits:
            edit()

    # --- episodes -------------------------------------------------------------------------
    def _restart(self, randomize: bool) -> None:
        if randomize:
            self.plant.reset()
            self._episode_start = self.plant.get_state()
        else:
            self.plant.set_state(self._episode_start)
        share_objects(self.plant, self.rollouts, torch.arange(1), self.config.samples_per_tile)
        self.smpc.reset_warm_start()
        self._executed_modes.clear()
        self.episode += 1

    # --- the loop ------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="live-planner", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                if self.paused:
                    with self._lock:
                        stepping = self._single_steps > 0
                        self._single_steps = max(0, self._single_steps - 1)
                    if not stepping:
                        self._apply_pending()
                        time.sleep(0.02)
                        continue
                self.run_once()
        except Exception as error:  # shown on the page; the server keeps serving
            self.error = f"planner stopped: {type(error).__name__}: {error}"
            raise

    def run_once(self) -> Snapshot:
        """One replan and its N_e executed steps (paced to real time if asked)."""
        self._apply_pending()
        smpc, plant, config = self.smpc, self.plant, self.config
        ghosts = _ghost_steps(config.horizon_steps, self.ghost_count)
        started = time.perf_counter()
        plan = smpc.plan(plant.get_state(), ghost_steps=ghosts)
        plan_s = time.perf_counter() - started
        self.plans += 1
        weights = smpc.weights.cpu()
        terms = (plan.term_costs[0, plan.elite[0]].cpu() * weights).tolist()
        term_costs = dict(zip(type(self.cost).term_names(), terms, strict=True))
        trace = _to_host(plan.trace)
        sample_modes = _shares(trace.modes[0].tolist())
        costs = plan.costs[0].cpu().numpy()
        execute_s, status, ticks = 0.0, "planning", time.perf_counter()
        for step in range(config.execution_steps):
            stepped = time.perf_counter()
            result = plant.step(plan.actions[:, step])
            execute_s += time.perf_counter() - stepped
            mode = int(result.contact_mode[0])
            if mode:
                self._executed_modes.append(mode)
            finished = bool(result.terminated[0] | result.truncated[0])
            status = _status(result, float(plant.steps[0]) * CONTROL_DT)
            self.snapshot = Snapshot(
                qpos=plant.sim.qpos[0].double().cpu().numpy(),
                goal=plant.goal[0].cpu().numpy(),
                episode=self.episode,
                episode_time_s=float(plant.steps[0]) * CONTROL_DT,
                status=status,
                plan_ms=1000 * plan_s,
                real_time_factor=config.execution_steps * CONTROL_DT / max(plan_s + execute_s, 1e-9),
                term_costs=term_costs,
                total_cost=float(sum(terms)),
                costs=costs,
                trace=trace,
                sample_modes=sample_modes,
                executed_modes=_shares(list(self._executed_modes)),
                mode_switch=_mode_switch(list(self._executed_modes)),
                outcomes=tuple(self._outcomes),
            )
            if self.realtime:
                ticks += CONTROL_DT
                time.sleep(max(0.0, ticks - time.perf_counter()))
            if finished:
                self._outcomes.append(f"episode {self.episode}: {status}")
                self._restart(randomize=True)
                break
        return self.snapshot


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
