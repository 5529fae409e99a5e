"""The task registry: task name -> task class, found in the `tasks` package.

A task is the module `tasks/<name>.py` that assigns `TASK = <its Task subclass>`; the
registry finds it by reading the package on first use (`tasks.catalogue`), so adding a
task edits no list (docs/ADDING_A_TASK.md). `TASKS` lists the tasks by `listing_rank`,
then by name.
"""

from __future__ import annotations

from collections.abc import Mapping

from tasks.base import Task, TaskConfig
from tasks.catalogue import Catalogue

TASKS: Mapping[str, type[Task]] = Catalogue(
    "tasks",
    "TASK",
    kind=Task,
    name_of=lambda task: task.name,
    what="task",
    order=lambda task: (task.listing_rank, task.name),
)


def make_task(name: str, config: TaskConfig | dict | None = None) -> Task:
    """Build a task by name; `config` may be a dict of overrides, validated by its model."""
    try:
        task_type = TASKS[name]
    except KeyError:
        raise ValueError(f"task={name!r} must be one of {', '.join(TASKS)}") from None
    if isinstance(config, dict):
        config = task_type.config_type(**config)
    return task_type(config)
