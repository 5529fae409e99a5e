"""The learner's environment step replayed as a CUDA graph, and the page's one-world step
compiled on the CPU, must step like the eager one."""

from __future__ import annotations

from dataclasses import fields

import pytest
import torch

from tasks.env import Env
from tasks.registry import make_task


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("task", ["toy_push", "spot_box_push"])
def test_captured_env_step_steps_like_the_eager_one(task: str) -> None:
    """Noise off, so both see the same numbers; the captured env resets after recording,
    the eager one resets once too, so their generators stay in step. Worlds reset between
    steps (outside the graph) must be seen by the next replay."""
    quiet = make_task(task, {"observation_noise": 0.0})
    captured_env, eager_env = (Env(quiet, "warp", nworld=8, seed=3) for _ in range(2))
    step = captured_env.captured_step()
    eager_env.reset()
    actions = torch.Generator().manual_seed(0)
    for t in range(6):
        action = (torch.rand(8, eager_env.action_size, generator=actions) * 2 - 1).cuda()
        results = step(action), eager_env.step(action)
        for field in fields(results[0]):
            captured, eager = (getattr(result, field.name) for result in results)
            torch.testing.assert_close(captured, eager, rtol=1e-4, atol=1e-4)
        if t == 2:
            for env in (captured_env, eager_env):
                env.reset(torch.tensor([1, 5], device=env.device))


@pytest.mark.slow
def test_compiled_one_world_step_steps_like_the_eager_one() -> None:
    """The page's plant and predictor (`Env.fused_step` with `compile_fused`): the same
    states and judgements as `step` without observing, to float32 rounding, through a
    reset between steps."""
    task = make_task("spot_box_push")
    compiled_env, eager_env = (Env(task, "mujoco", nworld=1, seed=3, compile_fused=c) for c in (True, False))
    step = compiled_env.fused_step()
    actions = torch.Generator().manual_seed(0)
    for t in range(8):
        action = torch.rand(1, eager_env.action_size, generator=actions) * 2 - 1
        results = step(action), eager_env.step(action, observe=False)
        for field in fields(results[0]):
            compiled, eager = (getattr(result, field.name) for result in results)
            torch.testing.assert_close(compiled, eager, rtol=1e-4, atol=1e-4)
        torch.testing.assert_close(compiled_env.sim.qpos, eager_env.sim.qpos, rtol=1e-4, atol=1e-4)
        if t == 3:
            for env in (compiled_env, eager_env):
                env.reset()
