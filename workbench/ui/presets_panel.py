"""The page's preset panel: freeze the live settings into an immutable file, load one, diff.

Freezing names the file after its content hash (`<name>-<hash8>.json`), so a frozen
preset is never overwritten and every dataset or run made from it can cite it. A file
that does not validate is listed too; loading it shows the validation error in the page.
The page writes only into the user's presets folder (where freezes go) and lists the
presets there and the shipped ones (installed with the package, so the list is the same from
any working directory; a user's file of the same name wins). A name the page sends that is
not a file directly in one of the two folders (a `..`, an absolute path, a link out of the folder) is refused
with one message, whether or not a file is there, so the page cannot probe the disk.
The app passes in the live settings, a way to apply a preset and what to do with a preset
file once it is frozen or loaded; the panel knows nothing else of the app.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import viser

from costs.registry import cost_model
from workbench.planning.smpc import PlannerConfig
from workbench.presets import InvalidPreset, Preset, load_preset, save_preset

NONE = "(choose)"


class PresetsPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        folder: Path,
        shipped: Path | None,
        current_preset: Callable[[str], Preset],
        apply_preset: Callable[[Preset], None],
        on_frozen: Callable[[Path], None],
    ) -> None:
        """`current_preset(name)`: the live settings; `apply_preset`: load settings into the
        live planner (raises ValueError for a preset it cannot plan); `on_frozen(path)`: told
        of the preset file that jobs now launch with, after a freeze or a load. `folder` is
        where freezes are written; `shipped`, read-only, is listed after it."""
        self.folder = folder
        self.folders = (folder,) if shipped is None else (folder, shipped)
        self.current_preset, self.apply_preset, self.on_frozen = current_preset, apply_preset, on_frozen
        with gui.add_folder("Presets"):
            self.name = gui.add_text("Name", initial_value=f"{current_preset('live').task}_tuned")
            freeze = gui.add_button("Freeze preset")
            freeze.on_click(lambda _: self.freeze())
            self.choice = gui.add_dropdown("Load", options=self._options(), initial_value=NONE)
            self.choice.on_update(lambda _: self.load(self.choice.value))
            refresh = gui.add_button("Refresh list")
            refresh.on_click(lambda _: self.refresh())
            self.message = gui.add_markdown("")
            self.diff = gui.add_markdown(self.diff_text())

    def _options(self) -> tuple[str, ...]:
        names = {path.name for folder in self.folders for path in folder.glob("*.json")}
        return (NONE, *sorted(name for name in names if self.preset_file(name)))

    def preset_file(self, filename: str) -> Path | None:
        """The file a page-sent name stands for: a `*.json` directly in the user's folder or,
        failing that, the shipped one, once links are resolved; None for anything else
        (existing or not)."""
        if not isinstance(filename, str) or not filename.endswith(".json") or Path(filename).name != filename:
            return None
        for folder in self.folders:
            try:
                folder = folder.resolve()
                path = (folder / filename).resolve()
            except (OSError, ValueError):  # a NUL byte, a link loop
                return None
            if path.parent == folder and path.is_file():
                return path
        return None

    def refresh(self) -> None:
        self.choice.options = self._options()

    def freeze(self) -> Path | None:
        """Write the live settings as a new preset; returns its path (None if rejected)."""
        try:
            draft = self.current_preset(self.name.value.strip() or "preset")
            preset = Preset(**{**draft.model_dump(), "name": f"{draft.name}-{draft.content_hash[:8]}"})
            path = save_preset(preset, self.folder)
        except (InvalidPreset, ValueError) as error:
            self.message.content = f"**Not frozen:** {error}"
            return None
        self.on_frozen(path)
        self.message.content = f"Frozen: `{path}`"
        self.refresh()
        self.diff.content = self.diff_text()
        return path

    def load(self, filename: str) -> None:
        if filename == NONE:
            return
        path = self.preset_file(filename)
        if path is None:
            listed = " and ".join(f"`{folder}`" for folder in self.folders)
            self.message.content = f"**Not loaded:** the page loads only the presets listed from {listed}."
            return
        try:
            preset = load_preset(path)
            self.apply_preset(preset)
        except (InvalidPreset, ValueError) as error:
            self.message.content = f"**Cannot load {filename}:** {error}"
            return
        self.on_frozen(path)
        self.message.content = f"Loaded `{filename}`"
        self.diff.content = self.diff_text(preset)

    def diff_text(self, preset: Preset | None = None) -> str:
        """Markdown of what differs from the task's defaults (the live settings if no preset)."""
        shown = preset or self.current_preset("live")
        weights, planner = shown.full_weights(), _dotted(shown.planner.model_dump())
        defaults = cost_model(shown.task).model_dump()
        rows = [f"| {k} | {defaults[k]:g} | {v:g} |" for k, v in weights.items() if v != defaults[k]]
        base = _dotted(PlannerConfig().model_dump())
        rows += [f"| {k} | {base.get(k, '—')} | {v} |" for k, v in planner.items() if v != base.get(k)]
        if not rows:
            return "Same as the task's defaults."
        return "Differs from the defaults:\n\n| setting | default | here |\n|---|---|---|\n" + "\n".join(rows)


def _dotted(settings: dict, prefix: str = "") -> dict[str, object]:
    """Nested settings (the optimizer's config) as one row each: `optimizer.elite_fraction`."""
    rows: dict[str, object] = {}
    for key, value in settings.items():
        if isinstance(value, dict):
            rows.update(_dotted(value, f"{prefix}{key}."))
        else:
            rows[f"{prefix}{key}"] = value
    return rows
