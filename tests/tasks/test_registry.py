"""The registries find tasks and cost models by reading their packages: a task is the
files docs/ADDING_A_TASK.md names, and nothing else."""

from __future__ import annotations

from pathlib import Path

import pytest

from costs.registry import COST_MODELS
from tasks.base import Task
from tasks.catalogue import Catalogue, modules_defining
from tasks.registry import TASKS
from workbench.presets import load_preset, shipped_presets_folder

SHIPPED = ["toy_push", "spot_reach", "spot_box_push", "spot_tire_upright", "spot_tire_roll", "g1_box_push"]


def _package(root: Path, monkeypatch: pytest.MonkeyPatch, name: str, modules: dict[str, str]) -> str:
    """A package `name` of `modules` (module name -> source) importable from `root`."""
    folder = root / name
    folder.mkdir()
    (folder / "__init__.py").write_text("")
    for module, source in modules.items():
        (folder / f"{module}.py").write_text(source)
    monkeypatch.syspath_prepend(str(root))
    return name


def _tasks(package: str) -> Catalogue:
    return Catalogue(package, "TASK", kind=Task, name_of=lambda task: task.name, what="task")


DROPPED_TASK = """
from tasks.toy_push import ToyPush


class Hop(ToyPush):
    name = "hop"


TASK = Hop
"""


def test_the_shipped_tasks_are_exactly_the_task_modules_listed_toy_first() -> None:
    assert list(TASKS) == SHIPPED
    assert modules_defining("tasks", "TASK") == sorted(SHIPPED)
    assert all(TASKS[name].name == name for name in TASKS)


def test_every_task_has_a_cost_model_and_a_shipped_default_preset_and_no_cost_model_lacks_a_task() -> None:
    assert sorted(COST_MODELS) == sorted(TASKS)
    for name in TASKS:
        assert COST_MODELS[name].task == name
        assert load_preset(shipped_presets_folder() / f"{name}_default.json").task == name


def test_a_task_module_dropped_into_a_package_is_found_without_importing_the_others(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    package = _package(
        tmp_path,
        monkeypatch,
        "dropped_tasks",
        {"hop": DROPPED_TASK, "helpers": "raise RuntimeError('a module without TASK is not imported')\n"},
    )
    catalogue = _tasks(package)
    assert list(catalogue) == ["hop"]
    assert catalogue["hop"].name == "hop" and "helpers" not in catalogue


def test_an_unknown_name_is_a_key_error_that_lists_the_known_ones() -> None:
    with pytest.raises(KeyError, match=r"no task 'cartpole'; known: toy_push, .*g1_box_push \(the modules of tasks/"):
        TASKS["cartpole"]
    with pytest.raises(KeyError, match="no cost model 'cartpole'; known: g1_box_push"):
        COST_MODELS["cartpole"]


def test_a_task_named_unlike_its_module_or_not_a_task_class_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    misnamed = _package(tmp_path, monkeypatch, "misnamed_tasks", {"skip": DROPPED_TASK})
    with pytest.raises(ValueError, match=r"misnamed_tasks/skip.py: TASK is named 'hop'; .* its module, 'skip'"):
        list(_tasks(misnamed))
    not_a_class = _package(tmp_path, monkeypatch, "factory_tasks", {"hop": "TASK = 'hop'\n"})
    with pytest.raises(TypeError, match=r"factory_tasks/hop.py: TASK='hop' must be a Task subclass"):
        list(_tasks(not_a_class))
