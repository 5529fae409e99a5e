"""The tasks as Gymnasium environments: registered ids, Gymnasium's own checker, vector autoreset."""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from tasks.gym_env import VectorTaskEnv, env_id
from tasks.registry import TASKS


def test_every_task_has_a_gymnasium_id_with_a_vector_entry_point() -> None:
    assert env_id("spot_box_push") == "smpc2rl/SpotBoxPush-v0"
    for task in TASKS:
        spec = gymnasium.spec(env_id(task))
        assert spec.vector_entry_point is not None
        assert spec.kwargs == {"task": task}


def test_toy_push_passes_gymnasiums_env_checker() -> None:
    env = gymnasium.make("tasks.gym_env:smpc2rl/ToyPush-v0")
    check_env(env.unwrapped, skip_render_check=True)
    observation, _ = env.reset(seed=3)
    assert observation.dtype == np.float32 and env.observation_space.contains(observation)
    _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
    assert reward in (0.0, -1.0) or terminated
    assert isinstance(terminated, bool) and isinstance(truncated, bool)


def test_make_vec_steps_worlds_together_and_resets_a_finished_one_on_the_next_step() -> None:
    envs = gymnasium.make_vec("smpc2rl/ToyPush-v0", num_envs=3)
    assert isinstance(envs.unwrapped, VectorTaskEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    observations, _ = envs.reset(seed=0)
    assert observations.shape == (3, *envs.single_observation_space.shape)
    assert envs.action_space.shape == (3, *envs.single_action_space.shape)
    zero = np.zeros(envs.action_space.shape, dtype=np.float32)
    limit = envs.unwrapped.env.task.config.max_steps
    finished = np.zeros(3, dtype=bool)
    for _ in range(limit):  # the time limit ends every episode that nothing else ends first
        observations, rewards, terminated, truncated, _ = envs.step(zero)
        assert observations.dtype == np.float32 and rewards.dtype == np.float64
        assert not (terminated & truncated).any()
        assert set(rewards[~terminated].tolist()) <= {-1.0}  # sparse: -1 until the goal
        if (terminated | truncated).any():
            finished = terminated | truncated
            break
    assert finished.any()
    observations, rewards, terminated, truncated, _ = envs.step(zero)
    assert (rewards[finished] == 0.0).all() and not (terminated | truncated)[finished].any()
    assert (envs.unwrapped.env.steps.numpy()[finished] == 0).all()  # a new episode, not stepped yet
    envs.close()
