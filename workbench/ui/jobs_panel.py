"""The page's job panel: launch collection, training, export and ablations, and watch them run.

Every launch first freezes the live settings (the same content gives the same file), so
a job always cites an immutable preset; the app passes in that freeze as a callback, so
the panel knows nothing else of the app. Jobs are read back from `runs/` once a second,
so jobs started before a server restart, or from another tab, show up as well. A
finished Train job's panel has a button that selects its run in the Compare panel (the
app passes that in as a callback too). Jobs get the page's backend only, not its whole
SimSpec: the page's rollout options trade planning quality for interactive speed, and a
dataset or a trained run must not inherit that trade from the page it was launched from.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import viser
import viser.uplot as uplot
from pydantic import ValidationError

from rl.dataset import FILTER_MODES, ContactFilter
from tasks.registry import make_task
from workbench.experiments.ablation_budgets import ABLATION_BUDGETS
from workbench.experiments.ablations.figures import ALL_FIGURES, FIGURES
from workbench.pipeline.jobs import Job, JobManager, JobProgress
from workbench.presets import describe_errors

EXPORT_FORMATS = ("npz", "hdf5", "minari", "rerun")
REFRESH_S = 1.0
PRESET_FILTER = "the preset's"  # collect with the filter the preset names (or none)


class JobsPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        manager: JobManager,
        backend: str,
        task: str,
        freeze_preset: Callable[[], Path | None],
        compare: Callable[[Path], None] | None = None,
    ) -> None:
        """`task`: the page's task (it sizes the default collection); `freeze_preset`: freeze
        the live settings, returning the preset file (None where they do not validate);
        `compare(policy)`: select a trained run's policy in the Compare panel (None: no
        such panel, no button)."""
        self.gui, self.manager, self.backend, self.freeze_preset = gui, manager, backend, freeze_preset
        self.compare = compare
        toy = task == "toy_push"
        self.has_object = make_task(task).object_body is not None  # what a contact filter can keep
        self.folder = gui.add_folder("Jobs")
        with self.folder:
            self.samples = gui.add_number("Samples to collect", initial_value=2000 if toy else 20_000, min=1, step=1)
            self.tiles = gui.add_number("Tiles", initial_value=8, min=1, max=4096, step=1, hint="episodes side by side")
            share = ContactFilter.model_fields["min_share"]
            with gui.add_folder("Contact filter", expand_by_default=False):
                self.keep_mode = gui.add_dropdown(
                    "Keep episodes in",
                    options=(PRESET_FILTER, *FILTER_MODES),
                    initial_value=PRESET_FILTER,
                    hint="only teacher episodes mostly in this contact mode reach the dataset (the paper's Q4)",
                )
                self.min_share = gui.add_slider(
                    "Least share", min=0.05, max=1.0, step=0.05, initial_value=share.default, hint=share.description
                )
            gui.add_button("Collect").on_click(lambda _: self.collect())
            self.steps = gui.add_number("Train env steps", initial_value=2000, min=1, step=1)
            gui.add_button("Train").on_click(lambda _: self.train())
            self.format = gui.add_dropdown("Export format", options=EXPORT_FORMATS, initial_value="npz")
            gui.add_button("Export dataset").on_click(lambda _: self.export())
            with gui.add_folder("Ablation", expand_by_default=False):
                self.figure = gui.add_dropdown("Figure", options=(*FIGURES, ALL_FIGURES), initial_value=FIGURES[0])
                self.seeds = gui.add_number(
                    "Seeds", initial_value=3, min=1, step=1, hint="training seeds per cell (the paper: 5)"
                )
                self.budget = gui.add_dropdown(
                    "Budget", options=tuple(ABLATION_BUDGETS), initial_value="small", hint="work per cell of the grid"
                )
                gui.add_button("Run ablation").on_click(lambda _: self.ablate())
            self.message = gui.add_markdown("")
        self.panels: dict[str, JobPanel] = {}
        self._refreshed = 0.0

    # --- launching ------------------------------------------------------------------------
    def _preset(self) -> Path | None:
        path = self.freeze_preset()
        if path is None:
            self.message.content = "**Freeze failed**; see the preset panel."
        return path

    def collect(self) -> Job | None:
        """`smpc2rl collect` of the frozen live settings; with a mode chosen under Contact
        filter, `--contact-mode` and `--min-mode-share` (else the preset's own filter)."""
        filter_flags = self._filter_flags()
        if filter_flags is None:
            return None
        preset = self._preset()
        if preset is None:
            return None
        samples, tiles = int(self.samples.value), int(self.tiles.value)
        folder = self.manager.next_folder("collect", preset.stem)
        args = [
            "collect", "--preset", str(preset), "--dataset-samples", str(samples), "--tiles", str(tiles),
            "--backend", self.backend, "--shard-samples", str(max(500, samples // 10)),
            "--out", str(folder / "dataset"), *filter_flags,
        ]  # fmt: skip
        return self._launch("collect", folder, args, folder / "dataset", samples)

    def _filter_flags(self) -> list[str] | None:
        """The collect flags of the chosen contact filter ([]: the preset's); None, with the
        reason shown, for a mode the dropdown does not offer or a share out of range."""
        mode = self.keep_mode.value
        if mode == PRESET_FILTER:
            return []
        if not self.has_object:
            self.message.content = "**Not started:** contact filter: this task has no object, so no contact modes"
            return None
        try:
            chosen = ContactFilter(modes=(mode,), min_share=float(self.min_share.value))
        except ValidationError as error:
            self.message.content = f"**Not started:** contact filter: {describe_errors(error)}"
            return None
        return ["--contact-mode", ",".join(chosen.modes), "--min-mode-share", str(chosen.min_share)]

    def train(self) -> Job | None:
        preset = self._preset()
        if preset is None:
            return None
        dataset = self.latest_dataset(preset)
        if dataset is None:
            self.message.content = f"**No finished dataset for `{preset.name}`**: collect one first."
            return None
        steps = int(self.steps.value)
        folder = self.manager.next_folder("train", preset.stem)
        args = [
            "train", "--preset", str(preset), "--dataset", str(dataset), "--steps", str(steps),
            "--backend", self.backend, "--out", str(folder / "run"),
        ]  # fmt: skip
        return self._launch("train", folder, args, folder / "run", steps)

    def export(self) -> Job | None:
        kind = self.format.value
        if kind not in EXPORT_FORMATS:  # the page sent a value the dropdown does not offer
            self.message.content = f"**Not exported:** the format must be one of {', '.join(EXPORT_FORMATS)}."
            return None
        preset = self._preset()
        dataset = self.latest_dataset(preset) if preset else None
        if dataset is None:
            self.message.content = "**No finished dataset to export**: collect one first."
            return None
        folder = self.manager.next_folder("export", preset.stem)
        target = folder / f"dataset.{'h5' if kind == 'hdf5' else kind}"
        args = ["export", str(dataset), "--to", kind, "--out", str(target)]
        return self._launch("export", folder, args, target, 1)

    def ablate(self) -> Job | None:
        """`smpc2rl ablate` of the chosen figure (or all of them, in one pool) on the frozen
        live settings; the runner sizes the grid, so the job's total comes from its progress
        file (for all figures, the one that counts every figure's cells)."""
        figure, budget = self.figure.value, self.budget.value
        if figure not in (*FIGURES, ALL_FIGURES) or budget not in ABLATION_BUDGETS:  # values the dropdowns do not offer
            self.message.content = (
                f"**Not started:** the figure must be one of {', '.join((*FIGURES, ALL_FIGURES))} "
                f"and the budget one of {', '.join(ABLATION_BUDGETS)}."
            )
            return None
        preset = self._preset()
        if preset is None:
            return None
        folder = self.manager.next_folder("ablate", f"{figure}-{preset.stem}")
        args = [
            "ablate", figure, "--preset", str(preset), "--seeds", str(int(self.seeds.value)), "--budget", budget,
            "--backend", self.backend, "--out", str(folder / "ablation"),
        ]  # fmt: skip
        return self._launch("ablate", folder, args, folder / "ablation", 0)

    def _launch(self, kind: str, folder: Path, args: list[str], output: Path, total: int) -> Job:
        job = self.manager.launch(kind, folder, args, output, total)
        self.message.content = f"Started `{job.id}`"
        self.refresh(force=True)
        return job

    def latest_dataset(self, preset: Path) -> Path | None:
        for job in reversed(self.manager.jobs()):
            if job.kind == "collect" and str(preset) in job.args and self.manager.progress(job).state == "done":
                return Path(job.output)
        return None

    # --- watching -------------------------------------------------------------------------
    def refresh(self, force: bool = False) -> None:
        if not force and time.monotonic() - self._refreshed < REFRESH_S:
            return
        self._refreshed = time.monotonic()
        for job in self.manager.jobs():
            if job.id not in self.panels:
                with self.folder:
                    self.panels[job.id] = JobPanel(self.gui, self.manager, job, self.compare)
            panel = self.panels[job.id]
            if not panel.finished:  # an ended job's files no longer change
                panel.update(self.manager.progress(job))


class JobPanel:
    def __init__(
        self, gui: viser.GuiApi, manager: JobManager, job: Job, compare: Callable[[Path], None] | None = None
    ) -> None:
        self.job = job
        self.finished = False
        self.compare_button = None
        with gui.add_folder(job.id, expand_by_default=True):
            self.bar = gui.add_progress_bar(0.0, animated=True)
            self.summary = gui.add_markdown("")
            self.curve = None
            if job.kind == "train":
                self.curve = gui.add_uplot(
                    data=(np.zeros(1), np.zeros(1)),
                    series=(uplot.Series(label="env steps"), uplot.Series(label="success", stroke="green", width=2)),
                    scales={"y": uplot.Scale(range=(0.0, 1.0))},
                    title="policy success rate",
                    aspect=2.0,
                )
            self.log = gui.add_markdown("")
            self.cancel = gui.add_button("Cancel")
            self.cancel.on_click(lambda _: manager.cancel(job))
            if job.kind == "train" and compare is not None:
                self.compare_button = gui.add_button(
                    "Compare with the teacher", disabled=True, hint="select this run in the Compare panel"
                )
                self.compare_button.on_click(lambda _: compare(self.policy()))

    def update(self, progress: JobProgress) -> None:
        self.bar.value = 100 * progress.fraction
        self.bar.animated = progress.state == "running"
        parts = [f"**{progress.state}**", f"{progress.done:,}/{progress.total:,}"]
        if progress.stage and progress.state == "running":
            parts.append(progress.stage)
        if progress.rate:
            parts.append(f"{progress.rate:,.1f}/s")
        if progress.eta_s is not None and progress.state == "running":
            parts.append(f"ETA {progress.eta_s:.0f} s")
        if progress.success_rate is not None:
            parts.append(f"success {progress.success_rate:.0%}")
        self.summary.content = " · ".join(parts)
        if self.curve is not None and progress.curve:
            steps, success = zip(*progress.curve, strict=True)
            self.curve.data = (np.array(steps, dtype=np.float64), np.array(success, dtype=np.float64))
        tail = "\n".join(progress.log_tail.splitlines()[-8:])
        self.log.content = f"```text\n{tail}\n```" if tail else ""
        if progress.state not in ("running", "starting"):
            self.cancel.disabled = True
            # A lost job (no exit record yet) may still get one: only an ended job's files are final.
            self.finished = progress.state in ("done", "failed", "cancelled")
            if self.compare_button is not None:
                self.compare_button.disabled = not self.policy().is_file()

    def policy(self) -> Path:
        """A train job's policy to compare: its best evaluated one, else its last checkpoint."""
        run = Path(self.job.output)
        return run / "best.pt" if (run / "best.pt").is_file() else run / "checkpoint.pt"
