"""Keeping a tile's K sample worlds consistent with the episode they plan for."""

from __future__ import annotations

import torch

from tasks.env import Env


def share_objects(source: Env, rollouts: Env, tiles: torch.Tensor, samples_per_tile: int) -> None:
    """Give tile i's sample worlds the per-world model parameters (the randomised object)
    of world i of `source`: the expert plans with the episode's true object."""
    count = rollouts.nworld // samples_per_tile
    for name, values in source.sim.model_fields.items():
        target = rollouts.sim.model_fields[name]
        grouped = target.view(count, samples_per_tile, *target.shape[1:])
        grouped[tiles.to(target.device)] = values[tiles.to(values.device)].to(target)[:, None]
    rollouts.sim.refresh_constants()
