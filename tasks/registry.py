"""The task registry: a name -> task class table, written out by hand.

Adding a task is one file (`tasks/<name>.py`, a `Task` subclass with its config) and
one line here; see docs/ADDING_A_TASK.md. Nothing registers itself at import time.
"""

from __future__ import annotations

from tasks.base import Task, TaskConfig
from tasks.g1_box_push import G1BoxPush
from tasks.spot_box_push import SpotBoxPush
from tasks.spot_reach import SpotReach
from tasks.spot_tire_roll import SpotTireRoll
from tasks.spot_tire_upright import SpotTireUpright
from tasks.toy_push import ToyPush

TASKS: dict[str, type[Task]] = {
    task.name: task for task in (ToyPush, SpotReach, SpotBoxPush, SpotTireUpright, SpotTireRoll, G1BoxPush)
}


def make_task(name: str, config: TaskConfig | dict | None = None) -> Task:
    """Build a task by name; `config` may be a dict of overrides, validated by its model."""
    try:
        task_type = TASKS[name]
    except KeyError:
        raise ValueError(f"task={name!r} must be one of {', '.join(TASKS)}") from None
    if isinstance(config, dict):
        config = task_type.config_type(**config)
    return task_type(config)
