"""Latency and noise randomisation of the actor's observations (`DeploymentRandomization`)."""

from __future__ import annotations

import pytest
import torch
from pydantic import ValidationError

from tasks.env import Env
from tasks.registry import make_task


def test_each_world_sees_the_observation_of_its_own_latency_ago_and_a_new_episode_has_no_past() -> None:
    task = make_task("spot_reach", {"observation_noise": 0.0, "deployment": {"max_latency_cycles": 3}})
    env = Env(task, nworld=8, seed=2)
    assert set(env.latency.tolist()) > {0}  # drawn per world, not all the same
    fresh = [task.observe(env)[0].clone()]
    action = torch.full((8, env.action_size), 0.5)
    seen = []
    for _ in range(5):
        seen.append(env.step(action).actor_obs)
        fresh.append(task.observe(env)[0].clone())
    for t, observed in enumerate(seen, start=1):
        for world, latency in enumerate(env.latency.tolist()):
            assert torch.equal(observed[world], fresh[max(t - latency, 0)][world]), (t, world, latency)
    actor, _ = env.reset(torch.tensor([0]))
    assert torch.equal(actor[0], task.observe(env)[0][0])


def test_without_it_nothing_is_delayed_and_the_generator_draws_nothing_more() -> None:
    """Presets without it (the paper's) keep drawing the episodes they drew before."""
    task = make_task("spot_reach", {"observation_noise": 0.0})
    assert not task.config.deployment.active
    env = Env(task, nworld=2, seed=4)
    before = env.generator.get_state()
    env._draw_deployment(torch.arange(2))
    assert torch.equal(env.generator.get_state(), before)
    result = env.step(torch.zeros(2, env.action_size))
    assert torch.equal(result.actor_obs, task.observe(env)[0]) and env._history is None


def test_noise_factor_is_drawn_per_episode_within_its_range_and_bounded() -> None:
    task = make_task("spot_reach", {"deployment": {"noise_scale": {"low": 0.5, "high": 2.0}}})
    env = Env(task, nworld=16, seed=1)
    assert 0.5 <= float(env.noise_scale.min()) < float(env.noise_scale.max()) <= 2.0
    with pytest.raises(ValidationError, match="max_latency_cycles"):
        make_task("spot_reach", {"deployment": {"max_latency_cycles": 5}})
    with pytest.raises(ValidationError, match=r"noise_scale\.low must be >= 0"):
        make_task("spot_reach", {"deployment": {"noise_scale": {"low": -1.0, "high": 1.0}}})
