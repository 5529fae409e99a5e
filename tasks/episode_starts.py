"""Episode start states drawn from a seed alone, so different runs face the same episodes.

Drawn from a simulator's own generator, episodes depend on whatever else that generator
feeds (batch sizes, restarts, tiles): the same seed would give a policy's evaluation and
its teacher's planning loop different episodes, and comparing them would compare two
samples. Here episode i depends only on the task,
its config, the seed and i: it is drawn in a one-world MuJoCo environment (resets only,
no stepping, so drawing 100 costs well under a second) and handed over as the state row
`Env.start` restarts a world from, on either backend. A longer run's first episodes are
a shorter run's episodes.
"""

from __future__ import annotations

import torch

from tasks.base import Task
from tasks.env import Env

DRAW = "episode_starts-1"
"""How evaluations draw their episodes, for stores whose numbers depend on it (a grid
folder refuses to mix cells evaluated on another draw). Changes with `draw`'s rule."""


def draw(task: Task, episodes: int, seed: int) -> torch.Tensor:
    """(episodes, state width) start rows for `Env.start`, in episode order."""
    if episodes < 1:
        raise ValueError(f"episodes={episodes} must be >= 1")
    env = Env(task, "mujoco", nworld=1, seed=seed)  # its construction draws one episode; skipped
    rows = []
    for _ in range(episodes):
        env.reset()
        rows.append(env.get_state())
    return torch.cat(rows)
