"""The page's Compare panel: a trained student beside its SMPC teacher, episode after episode.

Pick a policy of a run under the page's runs folder (its `best.pt`, `checkpoint.pt` or
an exported `policy.onnx`), how many episodes, their seed and which teacher (the live
weights and planner settings, or the preset the run was trained from). Start computes
one episode pair at a time on a worker thread (`workbench.pipeline.compare`: both from
the same start state, on the page's backend), then plays it in the scene at real time:
the policy's robot solid, the teacher's as a ghost. Each pair adds a row of completion
times, updates the running table and the histogram. While it runs the live planner is
held (paused, its drawings hidden) and let go after, through the `hold_live` callback;
with `current_preset` (the live settings) that is all the panel knows of the app.
A finished Train job's panel selects its run here (`select`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import viser
import viser.uplot as uplot

from costs.registry import cost_model
from rl.completion import CompletionTimes
from tasks.robots.base import CONTROL_DT
from workbench.pipeline.compare import (
    EXPORTED_SUFFIXES,
    Cancelled,
    Comparison,
    EpisodePair,
    Side,
    Summary,
    histogram,
    load_policy,
    provenance_of,
    summarize,
    trained_preset,
)
from workbench.planning.sim_spec import SimSpec
from workbench.presets import Preset
from workbench.ui.scene import ModelDrawing

NONE = "(choose a run)"
CHECKPOINTS = ("best.pt", "checkpoint.pt")
TEACHERS = ("live settings", "the run's preset")
MAX_EPISODES = 1000
PLAY_HZ = 30
END_HOLD_S = 0.6  # the last frame of a pair stays up this long before the next starts
EPISODE_ROWS = 10  # the latest pairs listed with their times
TEACHER_OPACITY = 0.35
POLICY_COLOR, TEACHER_COLOR = "#4363d8", "#f58231"


def policy_files(runs: Path) -> list[Path]:
    """The policies under `runs`, newest first: checkpoints, and exported files that have
    their metadata beside them (one walk of the folder, which also holds datasets)."""
    found = [
        path
        for path in runs.rglob("*")
        if path.name in CHECKPOINTS
        or (path.name.endswith(EXPORTED_SUFFIXES) and path.with_name(path.name + ".json").is_file())
    ]
    return sorted((path for path in found if path.is_file()), key=lambda path: path.stat().st_mtime, reverse=True)


def table_markdown(summary: Summary) -> str:
    """The running table: each side on its own successes, then the pair on what both solved."""
    n = summary.episodes

    def side(times: CompletionTimes) -> str:
        spread = f"{times.mean_s:.2f} ± {times.std_s:.2f} s" if times.count else "—"
        return f"{times.count}/{n} ({times.count / n:.0%}) | {spread}"

    both = summary.paired
    rows = [
        "| | solved | time (mean ± std) |",
        "|---|---|---|",
        f"| policy | {side(summary.policy)} |",
        f"| teacher | {side(summary.teacher)} |",
    ]
    solved = both["episodes_both_solved"]
    if solved:
        pair = (
            f"both solved **{solved}** of {n}: policy/teacher time **{both['policy_time_ratio']:.2f}** · "
            f"policy first in **{both['policy_faster_share']:.0%}**"
        )
    else:
        pair = f"no episode of {n} solved by both yet"
    return f"**{n} episode{'s' if n != 1 else ''}**\n\n" + "\n".join(rows) + f"\n\n{pair}"


def provenance_markdown(provenance: dict | None) -> str:
    """One line of what trained the policy, so a comparison names the code and physics behind it."""
    if not provenance:
        return "Trained before provenance was recorded."
    libraries = provenance.get("libraries") or {}
    versions = ", ".join(f"{name} {version}" for name, version in libraries.items() if version)
    return (
        f"Trained at `{provenance.get('code_version', '?')}`, seed {provenance.get('seed', '?')}, "
        f"{provenance.get('backend', '?')}; {versions}"
    )


def episodes_markdown(pairs: list[EpisodePair]) -> str:
    """The latest pairs' completion times (a dash with the outcome where a side failed)."""

    def time(side: Side) -> str:
        return f"{side.length_s:.2f} s" if side.succeeded else f"— ({side.outcome})"

    rows = [f"| {p.episode} | {time(p.policy)} | {time(p.teacher)} |" for p in pairs[-EPISODE_ROWS:][::-1]]
    return "| episode | policy | teacher |\n|---|---|---|\n" + "\n".join(rows)


def step_plot(edges: np.ndarray, *counts: np.ndarray) -> tuple[np.ndarray, ...]:
    """A histogram as uPlot lines (uPlot has no bars without a JavaScript path): each bin's
    count held flat from its left edge to just before its right one."""
    width = float(edges[1] - edges[0])
    x = np.stack([edges[:-1], edges[1:] - 1e-3 * width], axis=1).reshape(-1)
    return (x, *(np.repeat(c.astype(np.float64), 2) for c in counts))


class ComparePanel:
    def __init__(
        self,
        server: viser.ViserServer,
        model: mujoco.MjModel,
        runs: Path,
        preset_folders: tuple[Path, ...],
        sim: SimSpec,
        current_preset: Callable[[str], Preset],
        hold_live: Callable[[bool], None],
    ) -> None:
        """`model`: the page's (the comparison draws with it, so the policy must be of the
        page's task); `preset_folders`: where the run's preset is looked for;
        `current_preset(name)`: the live settings; `hold_live(True)`: pause the live
        planner and hide its drawings, `hold_live(False)`: let it go as it was."""
        self.server, self.model, self.runs, self.sim = server, model, runs, sim
        self.preset_folders, self.current_preset, self.hold_live = preset_folders, current_preset, hold_live
        self.task = current_preset("live").task
        self.pairs: list[EpisodePair] = []
        self.running = False
        self._starting = threading.Lock()  # two quick clicks start one comparison
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        # The solid policy, the teacher's ghost and the episode's goal, made at the first play.
        self.drawings: tuple[ModelDrawing, ModelDrawing, viser.IcosphereHandle] | None = None
        gui = server.gui
        with gui.add_folder("Compare"):
            self.choice = gui.add_dropdown("Policy", options=self._options(), initial_value=NONE)
            self.choice.on_update(lambda _: self._show_provenance())
            gui.add_button("Refresh runs").on_click(lambda _: self.refresh())
            self.teacher = gui.add_dropdown("Teacher", options=TEACHERS, initial_value=TEACHERS[0])
            self.episodes = gui.add_number("Episodes to compare", initial_value=10, min=1, max=MAX_EPISODES, step=1)
            self.seed = gui.add_number("Seed", initial_value=100, step=1, hint="100: the episodes `smpc2rl eval` runs")
            self.play = gui.add_checkbox("Play in the scene", initial_value=True, hint="off: only the numbers")
            self.start_button = gui.add_button("Start")
            self.start_button.on_click(lambda _: self.start())
            self.stop_button = gui.add_button("Stop", disabled=True)
            self.stop_button.on_click(lambda _: self._stop.set())
            self.status = gui.add_markdown("")
            self.provenance = gui.add_markdown("")
            self.table = gui.add_markdown("")
            self.times = gui.add_markdown("")
            self.plot = gui.add_uplot(
                data=(np.zeros(1), np.zeros(1), np.zeros(1)),
                series=(
                    uplot.Series(label="completion time (s)"),
                    uplot.Series(label="policy", stroke=POLICY_COLOR, fill=f"{POLICY_COLOR}40", width=2),
                    uplot.Series(label="teacher", stroke=TEACHER_COLOR, fill=f"{TEACHER_COLOR}40", width=2),
                ),
                scales={"x": uplot.Scale(time=False, auto=True)},
                title="solved episodes per completion time",
                aspect=1.8,
            )

    # --- choosing ---------------------------------------------------------------------------
    def _options(self) -> tuple[str, ...]:
        return (NONE, *(path.relative_to(self.runs).as_posix() for path in policy_files(self.runs)))

    def refresh(self) -> None:
        self.choice.options = self._options()

    def select(self, policy: Path) -> None:
        """Choose `policy` (a run's file under the runs folder), as a finished Train job asks."""
        self.refresh()
        try:
            name = policy.relative_to(self.runs).as_posix()
        except ValueError:
            name = None
        if name not in self.choice.options:
            self.status.content = f"**Not selected:** `{policy}` is no policy under `{self.runs}`."
            return
        self.choice.value = name
        self.status.content = f"Selected `{name}`: choose the episodes and press **Start**."
        self._show_provenance()

    def _show_provenance(self) -> None:
        path = self.policy_file(self.choice.value)
        try:
            self.provenance.content = provenance_markdown(provenance_of(path)) if path is not None else ""
        except (OSError, ValueError) as error:
            self.provenance.content = f"provenance unreadable: {error}"

    def policy_file(self, name: str) -> Path | None:
        """The file a page-sent name stands for: one of those listed, else None (the page
        cannot make the server load an arbitrary file)."""
        listed = {path.relative_to(self.runs).as_posix(): path for path in policy_files(self.runs)}
        return listed.get(name) if isinstance(name, str) else None

    # --- running ----------------------------------------------------------------------------
    def start(self) -> None:
        with self._starting:
            if self.running:
                return
            path = self.policy_file(self.choice.value)
            if path is None:
                self.status.content = "**Not started:** choose a policy from the list (Refresh runs finds new ones)."
                return
            self.running = True
            self._stop.clear()
            self.start_button.disabled, self.stop_button.disabled = True, False
            episodes = min(MAX_EPISODES, max(1, int(self.episodes.value)))  # whatever number the page sent
            settings = (path, self.teacher.value, episodes, int(self.seed.value), bool(self.play.value))
            self._worker = threading.Thread(target=self._run, args=settings, name="compare", daemon=True)
            self._worker.start()

    def stop(self) -> None:
        """Stop a running comparison and wait for its thread (the app's shutdown)."""
        self._stop.set()
        if self._worker is not None:
            self._worker.join(timeout=10)

    def _run(self, path: Path, teacher: str, episodes: int, seed: int, play: bool) -> None:
        held = False
        try:
            self.hold_live(True)  # before building: the teacher's planner then has the machine to itself
            held = True
            self.status.content = f"Loading `{path.name}` and the teacher…"
            comparison = self._comparison(path, teacher, episodes, seed)
            self.pairs = []
            for episode in range(episodes):
                self.status.content = f"Episode {episode + 1}/{episodes}: computing the policy's and the teacher's…"
                pair = comparison.pair(episode, self._stop.is_set)
                self.pairs.append(pair)
                self._show_numbers()
                if play:
                    self._play(pair, comparison, episodes)
                if self._stop.is_set():
                    raise Cancelled
            self.status.content = f"Done: {episodes} episodes of `{path.name}` (teacher: {teacher})."
        except Cancelled:
            self.status.content = f"Stopped after {len(self.pairs)} episodes."
        except Exception as error:  # shown in the page; the server keeps serving
            self.status.content = f"**Cannot compare:** {type(error).__name__}: {error}"
        finally:
            self._show_drawings(False)
            if held:
                self.hold_live(False)
            self.running = False
            self.start_button.disabled, self.stop_button.disabled = False, True

    def _comparison(self, path: Path, teacher: str, episodes: int, seed: int) -> Comparison:
        policy = load_policy(path)
        if policy.task != self.task:
            raise ValueError(f"{path.name} is a {policy.task} policy; this page plans {self.task}")
        if teacher == TEACHERS[0]:
            preset = self.current_preset("compare")
        elif teacher == TEACHERS[1]:
            preset = trained_preset(policy, self.preset_folders)
        else:  # a value the dropdown does not offer
            raise ValueError(f"the teacher must be one of {', '.join(TEACHERS)}")
        comparison = Comparison(
            policy, cost_model(preset.task, preset.weights), preset.planner, self.sim, episodes, seed
        )
        if comparison.env.model.nq != self.model.nq:
            raise ValueError(f"{path.name}'s task config builds another scene than the page's")
        return comparison

    def _show_numbers(self) -> None:
        self.table.content = table_markdown(summarize(self.pairs))
        self.times.content = episodes_markdown(self.pairs)
        self.plot.data = step_plot(*histogram(self.pairs))

    # --- playing ----------------------------------------------------------------------------
    def _show_drawings(self, visible: bool) -> None:
        if self.drawings is None:
            if not visible:
                return
            policy = ModelDrawing(self.server, self.model, "/compare/policy")
            teacher = ModelDrawing(self.server, self.model, "/compare/teacher", opacity=TEACHER_OPACITY)
            goal = self.server.scene.add_icosphere("/compare/goal", radius=0.06, color=(250, 190, 0))
            self.drawings = (policy, teacher, goal)
        policy, teacher, goal = self.drawings
        policy.set_visible(visible)
        teacher.set_visible(visible)
        goal.visible = visible

    def _play(self, pair: EpisodePair, comparison: Comparison, episodes: int) -> None:
        """Both sides at real time from their shared start; a side that ended holds its last frame."""
        self._show_drawings(True)
        policy, teacher, goal = self.drawings
        body = comparison.task.object_body
        with self.server.atomic():
            goal.position = tuple(float(v) for v in pair.goal)
            if body is not None:
                for drawing in (policy, teacher):
                    drawing.scale_body(self.model.body(body).id, pair.object_size_scale)
        frames = max(len(pair.policy.qpos), len(pair.teacher.qpos))
        began = time.perf_counter()
        while not self._stop.is_set():
            step = min(frames - 1, int((time.perf_counter() - began) / CONTROL_DT))
            with self.server.atomic():
                policy.show(pair.policy.qpos[min(step, len(pair.policy.qpos) - 1)])
                teacher.show(pair.teacher.qpos[min(step, len(pair.teacher.qpos) - 1)])
            self.status.content = (
                f"Episode {pair.episode + 1}/{episodes} · t = {step * CONTROL_DT:.1f} s · "
                f"policy (solid): {_state(pair.policy, step)} · teacher (ghost): {_state(pair.teacher, step)}"
            )
            if step == frames - 1:
                self._stop.wait(END_HOLD_S)
                return
            self._stop.wait(1 / PLAY_HZ)


def _state(side: Side, step: int) -> str:
    if step < len(side.qpos) - 1:
        return "running"
    return f"{side.outcome} at {side.length_s:.2f} s"
