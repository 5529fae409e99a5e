"""Every task as a Gymnasium environment, so any RL library that speaks Gymnasium can train on it.

`VectorTaskEnv` is a `gymnasium.vector.VectorEnv` over one batched `Env`: its worlds are the
sub-environments, stepped together on the simulator's device (classic MuJoCo threads, or
MuJoCo Warp on a GPU). `TaskEnv` is the same task with one world, a `gymnasium.Env`. Both
give what the project's own TD3 learns from:

- action: the task's delta action in [-1, 1]^d (it moves the robot's command, Section 3.2);
- observation: the actor's observation (with the task's observation noise), float32; with
  `observation="actor_critic"` a dict of it and the critic's exact observation ("actor",
  "critic"), the layout of the Minari export;
- reward: the paper's sparse reward: 0 at the goal, -1 otherwise, -2 / (1 - gamma) on a crash;
- `terminated`: success or crash (no future); `truncated`: the task's time limit.

The vector environment resets a finished sub-environment on the next `step` (Gymnasium's
next-step autoreset: that step ignores its action and returns the new episode's first
observation with reward 0). Importing this module registers one id per task,
`smpc2rl/<TaskClass>-v0`, in Gymnasium's registry (Gymnasium's convention; nothing else in
the package imports it):

    import gymnasium
    envs = gymnasium.make_vec("tasks.gym_env:smpc2rl/SpotBoxPush-v0", num_envs=64)
    env = gymnasium.make("tasks.gym_env:smpc2rl/ToyPush-v0")
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, Literal

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from tasks.env import Env
from tasks.registry import TASKS, make_task
from tasks.sim import Backend

NAMESPACE = "smpc2rl"
Observation = Literal["actor", "actor_critic"]


def env_id(task: str) -> str:
    """The Gymnasium id of a task: `spot_box_push` -> `smpc2rl/SpotBoxPush-v0`."""
    return f"{NAMESPACE}/{TASKS[task].__name__}-v0"


def env_spec(
    task: str, observation: Observation = "actor", task_config: dict[str, Any] | None = None
) -> gymnasium.envs.registration.EnvSpec:
    """The registered spec of `task` with this observation and task config: what a Minari
    dataset stores so that `recover_environment()` builds the environment it was collected in."""
    spec = gymnasium.spec(env_id(task))
    config = {"task_config": task_config} if task_config else {}
    return dataclasses.replace(spec, kwargs={**spec.kwargs, "observation": observation, **config})


def _build(task: str, task_config: dict[str, Any] | None, backend: Backend, nworld: int, seed: int, device: str | None):
    env = Env(make_task(task, task_config), backend, nworld, seed, device=device)
    actor, critic = env.reset()
    sizes = {"actor": actor.shape[1], "critic": critic.shape[1]}
    action = spaces.Box(-1.0, 1.0, (env.action_size,), np.float32)
    return env, sizes, action


def _observation_space(sizes: dict[str, int], observation: Observation) -> spaces.Space:
    def box(size: int) -> spaces.Box:
        return spaces.Box(-np.inf, np.inf, (size,), np.float32)

    if observation == "actor":
        return box(sizes["actor"])
    if observation == "actor_critic":
        return spaces.Dict({name: box(size) for name, size in sizes.items()})
    raise ValueError(f"observation={observation!r} must be 'actor' or 'actor_critic'")


def _numpy(values: torch.Tensor, dtype: type) -> np.ndarray:
    return values.detach().to("cpu").numpy().astype(dtype, copy=False)


def _observations(actor: torch.Tensor, critic: torch.Tensor, observation: Observation) -> Any:
    if observation == "actor":
        return _numpy(actor, np.float32)
    return {"actor": _numpy(actor, np.float32), "critic": _numpy(critic, np.float32)}


class VectorTaskEnv(VectorEnv):
    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "toy_push",
        task_config: dict[str, Any] | None = None,
        backend: Backend = "mujoco",
        device: str | None = None,
        seed: int = 0,
        observation: Observation = "actor",
    ) -> None:
        self.env, sizes, self.single_action_space = _build(task, task_config, backend, num_envs, seed, device)
        self.observation = observation
        self.single_observation_space = _observation_space(sizes, observation)
        self.num_envs = num_envs
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._finished = torch.zeros(num_envs, dtype=torch.bool, device=self.env.device)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """New episodes in every sub-environment; `seed` (one int) reseeds the task's draws."""
        if isinstance(seed, list):
            raise ValueError("seed must be one int for all sub-environments (they share one generator)")
        super().reset(seed=seed)
        if seed is not None:
            self.env.generator.manual_seed(seed)
        actor, critic = self.env.reset()
        self._finished.zero_()
        return _observations(actor, critic, self.observation), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        action = torch.as_tensor(np.asarray(actions, dtype=np.float32), device=self.env.device)
        result = self.env.step(action.reshape(self.num_envs, -1))
        actor, critic, reward = result.actor_obs, result.critic_obs, result.reward
        terminated, truncated = result.terminated, result.truncated
        if bool(self._finished.any()):  # next-step autoreset: these worlds start again instead
            worlds = torch.nonzero(self._finished).flatten()
            fresh_actor, fresh_critic = self.env.reset(worlds)
            actor = torch.where(self._finished[:, None], fresh_actor, actor)
            critic = torch.where(self._finished[:, None], fresh_critic, critic)
            reward = torch.where(self._finished, torch.zeros_like(reward), reward)
            terminated, truncated = terminated & ~self._finished, truncated & ~self._finished
        self._finished = terminated | truncated
        return (
            _observations(actor, critic, self.observation),
            _numpy(reward, np.float64),
            _numpy(terminated, np.bool_),
            _numpy(truncated, np.bool_),
            {},
        )


class TaskEnv(gymnasium.Env):
    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        task: str = "toy_push",
        task_config: dict[str, Any] | None = None,
        backend: Backend = "mujoco",
        device: str | None = None,
        seed: int = 0,
        observation: Observation = "actor",
    ) -> None:
        self.env, sizes, self.action_space = _build(task, task_config, backend, 1, seed, device)
        self.observation = observation
        self.observation_space = _observation_space(sizes, observation)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self.env.generator.manual_seed(seed)
        actor, critic = self.env.reset()
        return _observations(actor[0], critic[0], self.observation), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = torch.as_tensor(np.asarray(action, dtype=np.float32), device=self.env.device)
        result = self.env.step(action.reshape(1, -1))
        return (
            _observations(result.actor_obs[0], result.critic_obs[0], self.observation),
            float(result.reward[0]),
            bool(result.terminated[0]),
            bool(result.truncated[0]),
            {},
        )


def register() -> None:
    """Add `smpc2rl/<TaskClass>-v0` for every task to Gymnasium's registry (idempotent)."""
    for task in TASKS:
        if env_id(task) not in gymnasium.registry:
            gymnasium.register(
                id=env_id(task),
                entry_point=f"{__name__}:TaskEnv",
                vector_entry_point=f"{__name__}:VectorTaskEnv",
                kwargs={"task": task},
            )


register()
