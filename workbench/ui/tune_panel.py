"""The page's Tune panel: launch a weight search as a background job and watch its trials.

The search is `smpc2rl tune` run by the job manager (so it also shows, with a progress
bar and a cancel button, in the Jobs panel). This panel reads the chosen search's
`trials.jsonl` once a second and shows every trial as a point (success rate against
completion time, coloured by the share of contact steps in the task's intended mode),
the best so far, and a button that loads a chosen trial's weights into the live planner,
where the user can watch them and freeze them as a preset. The app passes in three
callbacks (the live settings as a preset, apply a preset, freeze the live settings), so
the panel knows nothing else of the app.
"""

from __future__ import annotations

import io
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser

from tasks.registry import make_task
from workbench.experiments.tune import TRIALS_FILE, best_trial, scatter_png, trial_points
from workbench.pipeline.jobs import Job, JobManager, _read_json, job_records
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset

REFRESH_S = 1.0
NONE = "(none yet)"


@dataclass(frozen=True)
class TrialsView:
    """What the panel draws of a search's trials (no viser in here, so it tests cheaply)."""

    numbers: list[int]
    success: list[float]
    time_s: list[float]  # the time limit for a trial without a success
    share: list[float]  # intended-mode share of contact steps (0 with no contact)
    best: dict | None
    options: tuple[str, ...]  # one label per trial, best first
    best_markdown: str


def trial_label(record: dict) -> str:
    scores = record["scores"]
    share = scores["intended_mode_share"]
    time_s = scores["completion_time_mean_s"]
    return (
        f"#{record['number']}: success {scores['success_rate']:.0%}"
        + (f" · intended {share:.0%}" if share is not None else "")
        + (f" · {time_s:.2f} s" if time_s is not None else " · no success")
    )


def trials_view(records: list[dict], time_limit_s: float) -> TrialsView:
    ranked = sorted(records, key=lambda r: (-r["objective"], r["number"]))
    best = best_trial(records)
    if best is None:
        text = "No trial finished yet."
    else:
        weights = ", ".join(f"{k} = {v:.3g}" for k, v in best["weights"].items())
        planner = ", ".join(f"{k} = {v}" for k, v in best["planner"].items())
        text = f"**Best so far** {trial_label(best)} (of {len(records)})  \n{weights}" + (
            f"  \nplanner: {planner}" if planner else ""
        )
    numbers, time_s, success, share = trial_points(records, time_limit_s)
    return TrialsView(
        numbers=numbers,
        success=success,
        time_s=time_s,
        share=share,
        best=best,
        options=tuple(trial_label(r) for r in ranked),
        best_markdown=text,
    )


def scatter_image(records: list[dict], time_limit_s: float, mode: str) -> np.ndarray | None:
    """The trials' scatter as an RGB array for `gui.add_image`; None without matplotlib."""
    png = scatter_png(records, time_limit_s, mode)
    if png is None:
        return None
    import matplotlib.pyplot as plt

    return (plt.imread(io.BytesIO(png), format="png")[:, :, :3] * 255).astype(np.uint8)


class TunePanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        manager: JobManager,
        backend: str,
        current_preset: Callable[[str], Preset],
        apply_preset: Callable[[Preset], None],
        freeze_preset: Callable[[], Path | None],
    ) -> None:
        """`current_preset(name)`: the live settings; `apply_preset`: load settings into
        the live planner; `freeze_preset`: freeze the live settings, returning the file."""
        self.gui, self.manager, self.backend = gui, manager, backend
        self.current_preset, self.apply_preset, self.freeze_preset = current_preset, apply_preset, freeze_preset
        live = current_preset("live")
        task = make_task(live.task, live.task_config)
        self.time_limit_s = task.config.time_limit_s
        self.mode = task.intended_mode.name.lower() if task.intended_mode is not None else "intended mode"
        self.records: list[dict] = []
        self._shown: tuple[str, int] | None = None  # (search, trials) drawn last
        self._lock = threading.RLock()
        self._updating = False  # set while refresh itself changes the dropdowns
        with gui.add_folder("Tune", expand_by_default=False):
            self.trials = gui.add_number("Trials", initial_value=30, min=1, step=1)
            self.episodes = gui.add_number("Episodes per trial", initial_value=16, min=1, step=1, hint="side by side")
            self.seed = gui.add_number("Seed", initial_value=0, step=1)
            self.planner = gui.add_checkbox("Also planner settings", initial_value=False, hint="sigma range and T")
            gui.add_button("Tune").on_click(lambda _: self.launch())
            self.search = gui.add_dropdown("Search", options=(NONE,), initial_value=NONE)
            self.search.on_update(lambda _: None if self._updating else self.refresh(force=True))
            self.plot = gui.add_image(np.full((10, 10, 3), 255, dtype=np.uint8), label="trials", format="png")
            self.best = gui.add_markdown("No search yet.")
            self.trial = gui.add_dropdown("Trial", options=(NONE,), initial_value=NONE)
            gui.add_button("Load trial into planner").on_click(lambda _: self.load())
            self.message = gui.add_markdown("")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="tune-panel", daemon=True)
        self._thread.start()

    # --- launching ----------------------------------------------------------------------
    def launch(self) -> Job | None:
        preset = self.freeze_preset()
        if preset is None:
            self.message.content = "**Freeze failed**; see the preset panel."
            return None
        trials = int(self.trials.value)
        folder = self.manager.next_folder("tune", preset.stem)
        args = [
            "tune", "--preset", str(preset), "--trials", str(trials), "--episodes", str(int(self.episodes.value)),
            "--seed", str(int(self.seed.value)), "--backend", self.backend, "--out", str(folder / "search"),
        ]  # fmt: skip
        if self.planner.value:
            args.append("--search-planner")
        job = self.manager.launch("tune", folder, args, folder / "search", trials)
        self.message.content = f"Started `{job.id}`"
        self.refresh(force=True, select=job.id)
        return job

    # --- watching -----------------------------------------------------------------------
    def searches(self) -> dict[str, Path]:
        return {job.id: Path(job.output) for job in reversed(self.manager.jobs()) if job.kind == "tune"}

    def _watch(self) -> None:
        while not self._stop.wait(REFRESH_S):
            try:
                self.refresh()
            except Exception as error:  # a file mid-write, or the server stopped under us
                try:
                    self.message.content = f"**Tune panel:** {error}"
                except Exception:
                    return

    def stop(self) -> None:
        self._stop.set()

    def refresh(self, force: bool = False, select: str | None = None) -> None:
        with self._lock:  # the watcher thread and page callbacks both refresh
            self._updating = True
            try:
                self._refresh(force, select)
            finally:
                self._updating = False

    def _refresh(self, force: bool, select: str | None) -> None:
        searches = self.searches()
        options = tuple(searches) or (NONE,)
        if tuple(self.search.options) != options:
            self.search.options = options
        if select is not None or self.search.value not in searches:
            self.search.value = select or options[0]
        folder = searches.get(self.search.value)
        if folder is None:
            return
        records = job_records(folder / TRIALS_FILE)  # a line being appended is not one yet
        if not force and self._shown == (self.search.value, len(records)):
            return
        self._shown = (self.search.value, len(records))
        self.records = records
        view = trials_view(records, self.time_limit_s)
        image = scatter_image(records, self.time_limit_s, self.mode) if records else None
        if image is not None:
            self.plot.image = image
        settings = _read_json(folder / "search.json")
        scored = f"  \nscored at K = {settings['planner']['samples_per_tile']}" if settings else ""
        self.best.content = view.best_markdown + scored
        chosen = self.trial.value
        self.trial.options = view.options or (NONE,)
        self.trial.value = chosen if chosen in view.options else (view.options[0] if view.options else NONE)

    def load(self) -> None:
        """The chosen trial's weights (and any searched planner settings) into the live
        planner; K and everything else stay the page's."""
        record = next((r for r in self.records if trial_label(r) == self.trial.value), None)
        if record is None:
            self.message.content = "**No trial chosen.**"
            return
        live = self.current_preset("live")
        try:
            planner = PlannerConfig(**{**live.planner.model_dump(), **record["planner"]})
            self.apply_preset(Preset(**{**live.model_dump(), "weights": record["weights"], "planner": planner}))
        except ValueError as error:  # pydantic's ValidationError included
            self.message.content = f"**Cannot load trial #{record['number']}:** {error}"
            return
        self.message.content = f"Loaded trial #{record['number']}; freeze it in the Presets panel to keep it."
