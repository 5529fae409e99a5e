"""The workbench page (`smpc2rl serve`): live SMPC tuning in a browser, built on viser.

The planner runs in its own thread (`workbench.planning.live`); this module draws its snapshots
and turns page edits into queued planner edits. GUI state lives on the server, so every
open tab shows the same sliders, scene and jobs. Panels: planner readouts and buttons,
cost weights and planner settings (generated from their pydantic models), rollout
drawing, contact modes, presets, a trained policy beside its teacher (Compare), background
jobs (collect, train, export, ablate) and the weight search. The presets, compare, jobs
and tune panels are handed plain callbacks built here (the live settings, apply a preset,
freeze, hold the live planner, select a run to compare), never the app itself.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np
import viser
import viser.uplot as uplot
from pydantic import ValidationError

from costs.registry import cost_model
from tasks.registry import make_task
from workbench.pipeline.jobs import JobManager
from workbench.planning.live import LivePlanner, Snapshot
from workbench.planning.sim_spec import CPU_SIM, SimSpec
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset, describe_errors, shipped_presets_folder
from workbench.ui.access import LOCAL_NAME_OF, guard
from workbench.ui.budget import ConnectionBudget
from workbench.ui.compare_panel import ComparePanel
from workbench.ui.controls import add_field_widgets
from workbench.ui.frame_cap import rate_marker, with_frame_cap
from workbench.ui.heap import HeapTrim, freeze_startup, unfreeze
from workbench.ui.jobs_panel import JobsPanel
from workbench.ui.optimizer_controls import OptimizerControls
from workbench.ui.presets_panel import PresetsPanel
from workbench.ui.redraw import DEFAULT_RENDER_HZ, MAX_RENDER_HZ, TRACE_STEP_STRIDE, clamped_render_hz
from workbench.ui.scene import ModelDrawing
from workbench.ui.tune_panel import TunePanel

COST_HISTORY = 120  # replans shown in the rolling cost plot
MODE_FILTERS = ("all", "arm", "legs", "body", "mixed", "none")
# The page plans one episode in real time: on a laptop CPU, past this many rollouts per
# replan a replan takes seconds, so K's box stops here, below PlannerConfig's bound
# (presets and the CLI may go higher).
PAGE_MAX_SAMPLES_PER_TILE = 4096
TERM_COLORS = ("#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#46f0f0", "#f032e6", "#bcf60c", "#008080")


class WorkbenchApp:
    def __init__(
        self,
        preset: Preset,
        sim: SimSpec = CPU_SIM,
        host: str = "127.0.0.1",
        port: int = 8080,
        presets_dir: Path = Path("presets"),
        runs_dir: Path = Path("runs"),
        realtime: bool = True,
        adaptive_samples: bool | None = None,
        keep_real_time: bool = False,
        shadows: bool | None = None,
        render_hz: int | None = None,
        idle_without_clients: bool = True,
        connection_budget: ConnectionBudget | None = None,
    ) -> None:
        """`sim`: where the page's planner and plant run (`SimSpec`; the jobs the page
        starts take its backend). `adaptive_samples`: adapt K to real time (default: on for the CPU backend).
        `keep_real_time`: the plant never waits for a slow replan (`LivePlanner`).
        `shadows`: cast shadows in the scene (default: only with the GPU backend, since a
        machine without a GPU draws the page in software, where shadows multiply the cost
        of every frame). `render_hz`: scene redraws per second (default: the backend's
        `DEFAULT_RENDER_HZ`; the page's slider changes it). `idle_without_clients`: the
        planner rests while no tab is open (the drawing loop looks once per redraw, so a
        new tab wakes it within one).
        `connection_budget`: what connections may cost (default: `workbench.ui.budget`'s)."""
        render_hz = DEFAULT_RENDER_HZ[sim.backend] if render_hz is None else render_hz
        if not 1 <= render_hz <= MAX_RENDER_HZ:
            raise ValueError(f"render_hz={render_hz} must be within [1, {MAX_RENDER_HZ}] redraws per second")
        self.render_hz = render_hz
        self.trace_stride = TRACE_STEP_STRIDE[sim.backend]
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner shows an address without the token
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        # Before anything is drawn: a foreign page never sees state.
        self.access = guard(
            self.server, budget=connection_budget, page_answer=lambda page: with_frame_cap(page, self.render_hz)
        )
        self.requested_port = port
        self.preset = preset  # what the page started from: its task, training and thresholds
        self.live = LivePlanner(
            make_task(preset.task, preset.task_config),
            cost_model(preset.task, preset.weights),
            preset.planner,
            sim,
            realtime=realtime,
            adaptive_samples=adaptive_samples,
            keep_real_time=keep_real_time,
        )
        self.backend = sim.backend
        self.render_enabled = True
        self.shadows = sim.backend == "warp" if shadows is None else shadows
        self.idle_without_clients = idle_without_clients
        self._stop = threading.Event()
        self._last_snapshot: Snapshot | None = None
        self._last_trace = None
        self._cost_history: deque[tuple[int, list[float]]] = deque(maxlen=COST_HISTORY)
        self._goal_episode = -1
        self.frozen: Path | None = None  # the preset file jobs launch with (set by freeze or load)
        self._held = False  # the Compare panel is playing: the live planner waits, undrawn
        self._scene_lock = threading.Lock()  # a live frame being drawn finishes before a hold hides it
        self.heap = HeapTrim()  # closed connections' memory goes back to the system
        self._build_scene()
        self._build_planner_panel()
        gui, manager = self.server.gui, JobManager(runs_dir)
        self.presets = PresetsPanel(
            gui, presets_dir, shipped_presets_folder(), self.current_preset, self.apply_preset, self._on_frozen
        )
        self.compare = ComparePanel(
            self.server,
            self.live.plant.model,
            runs_dir,
            self.presets.folders,
            sim,
            self.current_preset,
            self.hold_live,
        )
        self.jobs = JobsPanel(gui, manager, sim.backend, preset.task, self.presets.freeze, self.compare.select)
        self.tune = TunePanel(gui, manager, sim.backend, self.current_preset, self.apply_preset, self.presets.freeze)
        self._thread = threading.Thread(target=self._render_loop, name="render", daemon=True)

    # --- lifecycle ----------------------------------------------------------------------
    def start(self) -> None:
        freeze_startup()  # later collections walk only what came after (workbench.ui.heap)
        self.live.start()
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self.compare.stop()
        self.live.stop()
        self._thread.join(timeout=5)
        self.server.stop()
        unfreeze()

    @property
    def port(self) -> int:
        """The port bound: viser moves on to the next free one when the requested one is taken."""
        return self.server.get_port()

    @property
    def url(self) -> str:
        """The page's address on this machine, with this launch's access token (nothing else
        opens the page). Listening on every interface, it names loopback, which browsers
        open where they refuse 0.0.0.0; other machines use `address_for(<this host's name>)`."""
        host = self.server.get_host()
        return self.address_for(LOCAL_NAME_OF.get(host, host))

    def address_for(self, host: str) -> str:
        return f"http://{f'[{host}]' if ':' in host else host}:{self.port}/{self.access.token}/"

    # --- scene ----------------------------------------------------------------------------
    def _build_scene(self) -> None:
        scene, model = self.server.scene, self.live.plant.model
        scene.set_up_direction("+z")
        self.server.initial_camera.position = (-2.2, -3.2, 2.4)
        self.server.initial_camera.look_at = (0.8, 0.0, 0.3)
        scene.add_grid("/grid", width=12, height=12, cell_size=0.5, plane="xy")
        scene.configure_default_lights(True, cast_shadow=self.shadows)
        self.plant_drawing = ModelDrawing(self.server, model, "/plant")
        self.ghosts = [
            ModelDrawing(self.server, model, f"/ghost{i}", opacity=0.25) for i in range(self.live.ghost_count)
        ]
        self.goal = scene.add_transform_controls("/goal", scale=0.4, disable_rotations=True, depth_test=False)
        scene.add_icosphere("/goal/marker", radius=0.06, color=(250, 190, 0))
        self.goal.on_update(lambda _: self.live.set_goal(tuple(float(v) for v in self.goal.position)))
        self.traces = None
        body = self.live.task.object_body
        self._object_body = model.body(body).id if body is not None else None

    # --- planner panel ----------------------------------------------------------------------
    def _build_planner_panel(self) -> None:
        gui, live = self.server.gui, self.live
        gui.configure_theme(control_width="large")
        with gui.add_folder("Planner"):
            self.status = gui.add_markdown("starting…")
            self.paused = gui.add_checkbox("Pause", initial_value=False)
            self.paused.on_update(lambda _: live.pause(self.paused.value or self._held))
            step = gui.add_button("Step (plan once)")
            step.on_click(lambda _: live.single_step())
            reset = gui.add_button("Reset episode")
            reset.on_click(lambda _: live.reset(randomize=False))
            randomize = gui.add_button("Randomise episode")
            randomize.on_click(lambda _: live.reset(randomize=True))
            self.adaptive = gui.add_checkbox(
                "Adapt K to real time",
                initial_value=live.adaptive_samples,
                hint="lower K while a replan takes longer than the steps it buys; presets keep your K",
            )
            self.adaptive.on_update(lambda _: live.set_adaptive_samples(self.adaptive.value))
            self.error = gui.add_markdown("")
            terms = [
                uplot.Series(label=name, stroke=TERM_COLORS[i % len(TERM_COLORS)], width=2)
                for i, name in enumerate(self._term_names())
            ]
            self.cost_plot = gui.add_uplot(
                data=tuple(np.zeros(1) for _ in range(len(terms) + 1)),
                series=(uplot.Series(label="replan"), *terms),
                scales={"x": uplot.Scale(time=False, auto=True)},
                title="elite cost per term (weighted)",
                aspect=1.6,
            )
        with gui.add_folder("Cost weights"):
            self.weight_widgets = add_field_widgets(
                gui, type(live.cost), live.cost, lambda name, value: self._edit(live.set_weights, {name: value})
            )

        def set_planner(change: dict) -> None:
            live.set_planner(**change)

        with gui.add_folder("Planner settings", expand_by_default=False):
            self.planner_widgets = add_field_widgets(
                gui,
                PlannerConfig,
                live.config,
                lambda name, value: self._edit(set_planner, {name: value}),
                fields=[name for name in PlannerConfig.model_fields if name != "optimizer"],
                caps={"samples_per_tile": PAGE_MAX_SAMPLES_PER_TILE},
            )
            self.optimizer_controls = OptimizerControls(
                gui, live.config.optimizer, lambda optimizer: self._edit(set_planner, {"optimizer": optimizer})
            )
        with gui.add_folder("Rollouts"):
            self.show_rollouts = gui.add_checkbox("Show top-k traces", initial_value=True)
            self.show_ghosts = gui.add_checkbox("Show elite ghosts", initial_value=True)
            self.top_k = gui.add_slider("k", min=1, max=64, step=1, initial_value=16)
            self.mode_filter = gui.add_dropdown("Only mode", options=MODE_FILTERS, initial_value="all")
            self.render_box = gui.add_checkbox("Render scene", initial_value=True, hint="off: measure planning alone")
            self.render_box.on_update(lambda _: setattr(self, "render_enabled", self.render_box.value))
            self.render_hz_slider = gui.add_slider(
                "Redraws/s",
                min=1,
                max=MAX_RENDER_HZ,
                step=1,
                initial_value=self.render_hz,
                hint="lower: choppier motion, more replans where the browser draws on the planner's cores",
            )
            self.render_hz_slider.on_update(lambda _: self._set_render_hz(self.render_hz_slider.value))
            self.shadows_box = gui.add_checkbox(
                "Shadows", initial_value=self.shadows, hint="off: much cheaper frames where the browser has no GPU"
            )
            self.shadows_box.on_update(
                lambda _: self.server.scene.configure_default_lights(True, cast_shadow=self.shadows_box.value)
            )
        with gui.add_folder("Contact modes"):
            self.modes = gui.add_markdown("")
        # Outside every folder, which a collapse would take out of the page: the browser's
        # own frame rate where it draws in software (workbench.ui.frame_cap).
        self.frame_cap = gui.add_html(rate_marker(self.render_hz))

    def _set_render_hz(self, value: float) -> None:
        """The scene's redraw rate, and with it the browser's own frame cap."""
        self.render_hz = clamped_render_hz(value)
        self.frame_cap.content = rate_marker(self.render_hz)

    def _term_names(self) -> list[str]:
        return type(self.live.cost).term_names()

    def _edit(self, apply, change: dict) -> None:
        """Apply a page edit; a value the model rejects is reported in the page."""
        try:
            apply(change)
            self.error.content = ""
        except (ValidationError, ValueError) as error:
            self.error.content = f"**Rejected:** {_one_line(error)}"

    def apply_preset(self, preset: Preset) -> None:
        """Load a preset of the current task: weights and planner settings, at the next replan."""
        if preset.task != self.preset.task:
            raise ValueError(f"preset is for {preset.task}; this page plans {self.preset.task}")
        self.live.set_weights(preset.full_weights())
        self.live.set_planner(**preset.planner.model_dump())
        for name, widget in self.weight_widgets.items():
            widget.value = preset.full_weights()[name]
        for name, widget in self.planner_widgets.items():
            widget.value = getattr(preset.planner, name)
        self.optimizer_controls.show(preset.planner.optimizer)

    def hold_live(self, holding: bool) -> None:
        """While the Compare panel plays, the live planner pauses and its drawings (robot,
        ghosts, traces, goal) hide; let go, both come back as they were (paused stays
        paused)."""
        with self._scene_lock, self.server.atomic():
            self._held = holding
            self.live.pause(holding or self.paused.value)
            self.plant_drawing.set_visible(not holding)
            for ghost in self.ghosts:
                ghost.set_visible(not holding and self.show_ghosts.value)
            self.goal.visible = not holding
            if self.traces is not None:
                self.traces.visible = not holding

    def _on_frozen(self, path: Path) -> None:
        self.frozen = path

    def current_preset(self, name: str) -> Preset:
        base = self.preset
        return Preset(
            name=name,
            task=base.task,
            task_config=base.task_config,
            weights=self.live.cost.model_dump(),
            planner=self.live.config,
            training=base.training,
            thresholds=base.thresholds,
        )

    # --- drawing --------------------------------------------------------------------------
    def _render_loop(self) -> None:
        while not self._stop.is_set():
            started = time.perf_counter()
            if self.idle_without_clients:
                self.live.set_idle(not self.server.get_clients())
            snapshot = self.live.snapshot
            if self.live.error:
                self.error.content = f"**{self.live.error}**"
            with self._scene_lock:
                drawing = self.render_enabled and not self._held
                if snapshot is not None and snapshot is not self._last_snapshot and drawing:
                    self._draw(snapshot)
                    self._last_snapshot = snapshot
            self.jobs.refresh()
            self.heap.after_handshakes(self.access.budget.admitted, self.access.budget.last_handshake)
            self._stop.wait(max(0.0, 1 / self.render_hz - (time.perf_counter() - started)))

    def _draw(self, snapshot: Snapshot) -> None:
        with self.server.atomic():
            self.plant_drawing.show(snapshot.qpos)
            if snapshot.episode != self._goal_episode:  # a new episode: new goal, new object size
                self.goal.position = snapshot.goal
                self._goal_episode = snapshot.episode
                if self._object_body is not None:
                    for drawing in (self.plant_drawing, *self.ghosts):
                        drawing.scale_body(self._object_body, snapshot.object_size_scale)
            if snapshot.trace is not self._last_trace:
                self._last_trace = snapshot.trace
                self._draw_plan(snapshot)

    def _draw_plan(self, snapshot: Snapshot) -> None:
        trace = snapshot.trace
        for index, ghost in enumerate(self.ghosts):
            visible = self.show_ghosts.value and index < trace.ghost_qpos.shape[1]
            ghost.set_visible(visible)
            if visible:
                ghost.show(trace.ghost_qpos[0, index].numpy())
        self._draw_traces(snapshot)
        self._readouts(snapshot)

    def _draw_traces(self, snapshot: Snapshot) -> None:
        trace, costs = snapshot.trace, snapshot.costs
        chosen = np.argsort(np.where(np.isfinite(costs), costs, np.inf))
        wanted = self.mode_filter.value
        if wanted != "all":
            modes = trace.modes[0].numpy()
            code = MODE_FILTERS.index(wanted) if wanted != "none" else 0
            chosen = [i for i in chosen if modes[i] == code]
        chosen = [i for i in chosen if np.isfinite(costs[i])][: int(self.top_k.value)]
        if self.traces is not None:
            self.traces.remove()
            self.traces = None
        if not self.show_rollouts.value or not chosen:
            return
        steps = trace.points.shape[2]
        drawn = np.unique(np.r_[0 : steps : self.trace_stride, steps - 1])  # the planned steps joined
        points = trace.points[0].numpy()[chosen][:, drawn]  # (k, D, P, 3)
        k, joined, count, _ = points.shape
        segments = np.stack([points[:, :-1], points[:, 1:]], axis=3)  # (k, D-1, P, 2, 3)
        rank = np.linspace(0.0, 1.0, k)[:, None, None, None]  # 0: cheapest (green) .. 1: red
        color = np.concatenate([rank * 230, (1 - rank) * 200 + 30, np.full_like(rank, 40)], axis=-1)
        colors = np.broadcast_to(color[:, :, :, None, :], (k, joined - 1, count, 2, 3))
        self.traces = self.server.scene.add_line_segments(
            "/traces",
            points=segments.reshape(-1, 2, 3).astype(np.float32),
            colors=colors.reshape(-1, 2, 3).astype(np.uint8),
            thickness=3,
            thickness_units="screen",
        )

    def _readouts(self, snapshot: Snapshot) -> None:
        live = self.live
        self.status.content = (
            f"**{self.preset.task}** on {self.backend} · episode {snapshot.episode} · "
            f"t = {snapshot.episode_time_s:.1f} s · {snapshot.status}  \n"
            f"plan {snapshot.plan_ms:.0f} ms · could run at **{snapshot.real_time_factor:.2f}x real time** · "
            f"plant at {min(1.0, snapshot.plant_rate):.2f}x · "
            f"{_samples_readout(snapshot.samples_per_tile, live.config.samples_per_tile, live.adaptive_samples)} · "
            f"total cost {snapshot.total_cost:.1f}"
            + ("  \n" + " · ".join(snapshot.outcomes[-3:]) if snapshot.outcomes else "")
        )
        self._cost_history.append((live.plans, list(snapshot.term_costs.values())))
        plans = np.array([plan for plan, _ in self._cost_history], dtype=np.float64)
        values = np.array([terms for _, terms in self._cost_history], dtype=np.float64)
        self.cost_plot.data = (plans, *(values[:, i] for i in range(values.shape[1])))
        samples = _mix(snapshot.sample_modes)
        executed = _mix(snapshot.executed_modes)
        warning = f"\n\n⚠️ **{snapshot.mode_switch}**" if snapshot.mode_switch else ""
        self.modes.content = f"samples (dominant mode): {samples}  \nexecuted (last 50 steps): {executed}{warning}"


def _samples_readout(planned: int, chosen: int, adaptive: bool) -> str:
    """The K in use; with adaptive K, the user's K beside it."""
    if not adaptive:
        return f"K = {planned}"
    return f"K = {planned} (adaptive, up to {chosen})"


def _mix(shares: dict[str, float]) -> str:
    parts = [f"{name} {share:.0%}" for name, share in shares.items() if share > 0 and name != "none"]
    untouched = shares.get("none", 0.0)
    return (", ".join(parts) or "no contact") + (f" (no contact: {untouched:.0%})" if untouched else "")


def _one_line(error: Exception) -> str:
    return describe_errors(error) if isinstance(error, ValidationError) else str(error)
