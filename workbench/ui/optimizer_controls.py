"""The planner's update rule on the page: a dropdown of the rules, and the chosen rule's settings.

`PlannerConfig.optimizer` holds one of several configs told apart by `name`, so it is not
one widget: the dropdown lists `workbench.planning.optimizers.OPTIMIZERS` (adding a rule
adds its option), and each rule's own settings are generated from its `Config` into a
folder shown only while that rule is chosen. An edit sends the whole nested config.
"""

from __future__ import annotations

from collections.abc import Callable

import viser
from pydantic import BaseModel

from workbench.planning.optimizers import OPTIMIZERS
from workbench.planning.smpc import PlannerConfig
from workbench.ui.controls import Widget, add_field_widgets


class OptimizerControls:
    def __init__(self, gui: viser.GuiApi, config: BaseModel, on_change: Callable[[dict], None]) -> None:
        """`config`: the live optimizer config; `on_change(optimizer)`: the chosen rule and its
        settings, as `PlannerConfig.optimizer` takes them."""
        self.on_change = on_change
        hint = PlannerConfig.model_fields["optimizer"].description
        self.choice = gui.add_dropdown("optimizer", options=tuple(OPTIMIZERS), initial_value=config.name, hint=hint)
        self.folders: dict[str, viser.GuiFolderHandle] = {}
        self.settings: dict[str, dict[str, Widget]] = {}
        for name, optimizer in OPTIMIZERS.items():
            fields = [field for field in optimizer.Config.model_fields if field != "name"]
            if not fields:
                continue
            values = config if config.name == name else optimizer.Config()
            with gui.add_folder(f"{name} settings") as folder:
                self.settings[name] = add_field_widgets(
                    gui, optimizer.Config, values, lambda *_, owner=name: self._setting_edited(owner), fields=fields
                )
            self.folders[name] = folder
        self._show_folder()
        self.choice.on_update(lambda _: self._chosen())

    @property
    def value(self) -> dict:
        name = self.choice.value
        return {"name": name, **{field: widget.value for field, widget in self.settings.get(name, {}).items()}}

    def show(self, config: BaseModel) -> None:
        """Set the widgets to `config` (a loaded preset); the planner hears of each change."""
        for field, widget in self.settings.get(config.name, {}).items():
            widget.value = getattr(config, field)  # a hidden rule's edit is not sent
        self.choice.value = config.name

    def _show_folder(self) -> None:
        for name, folder in self.folders.items():
            folder.visible = name == self.choice.value

    def _chosen(self) -> None:
        self._show_folder()
        self.on_change(self.value)

    def _setting_edited(self, owner: str) -> None:
        if owner == self.choice.value:
            self.on_change(self.value)
