"""What a training run will hold in memory, checked before any of it is allocated.

`Trainer` builds its exploration worlds, its evaluation worlds, the online replay buffer
and the expert buffer. Each setting can lie within its bounds while together they ask
for more than the machine has (`num_envs` 1,000,000 builds for minutes, then swaps or is
killed). `require_training_memory` adds the parts up first and refuses with each part's
share and the free memory, naming the settings to lower.

What a world costs is measured, not guessed: classic MuJoCo keeps a state row and a few
bound fields per world, Warp the whole of MjData, and the robot's controller and a
step's temporaries add to either. Probe environments of the run's own task, backend and
device are built and stepped, and the growth of the memory in use
(`tasks.memory.used_bytes`) from a small probe to a larger one, over the worlds between
them, is one world's cost. Runs of at most `CHECK_FROM_WORLDS` worlds skip the probes,
which would cost more than such a run's worlds; their replay buffer is still checked
where it is allocated (`rl.buffer.ReplayBuffer`).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import torch

from rl.buffer import buffer_bytes, transition_sizes
from rl.config import TD3Config
from tasks import memory
from tasks.base import Task
from tasks.env import Env
from tasks.memory import InsufficientMemory
from tasks.sim import Backend

# At most this many worlds (exploration and evaluation) fit on any machine these tasks run
# on: 1,024 G1 worlds hold about 25 MB on classic MuJoCo.
CHECK_FROM_WORLDS = 1024
# The probes' worlds: the first takes the one-time costs (kernels, the controller's
# weights), the difference between the other two is measured.
PROBE_WORLDS = (1, 64, 1088)


@dataclass(frozen=True)
class WorldCost:
    bytes_per_world: int
    device: torch.device  # where the worlds live
    sizes: dict[str, int]  # a transition's fields (`rl.buffer.transition_sizes`)


def _on(device: torch.device) -> torch.device:
    """`cuda` as the card it means, so that two names of one device add up."""
    if device.type == "cuda" and device.index is None:
        return torch.device("cuda", torch.cuda.current_device())
    return device


def _size(count: int) -> str:
    return f"{count / 2**30:,.1f} GiB" if count >= 2**30 else f"{count / 2**10:,.1f} kB"


def _stepped(task: Task, backend: Backend, nworld: int, model: mujoco.MjModel, device: str | None) -> Env:
    env = Env(task, backend, nworld=nworld, seed=0, model=model, device=device)
    env.step(torch.zeros(nworld, env.action_size, device=env.device))
    env.sim.synchronize()
    return env


def measure_world(task: Task, backend: Backend, model: mujoco.MjModel, device: str | None) -> WorldCost:
    """One world's memory on its device, from probes (see the module docstring); never
    less than its state row."""
    # The probes build robots whose networks draw from torch's global generator: forked, so
    # a run draws the same weights whether or not it was measured.
    with torch.random.fork_rng(devices=[]):
        return _measure_world(task, backend, model, device)


def _measure_world(task: Task, backend: Backend, model: mujoco.MjModel, device: str | None) -> WorldCost:
    warm, small, large = PROBE_WORLDS
    probes = [_stepped(task, backend, warm, model, device)]
    where = _on(probes[0].device)
    costs = []
    for nworld in (small, large):
        before = memory.used_bytes(where)
        probes.append(_stepped(task, backend, nworld, model, device))  # kept: the next cannot reuse its memory
        costs.append(memory.used_bytes(where) - before)
    measured = (costs[1] - costs[0]) // (large - small)
    state_row = probes[2].sim.get_state().nbytes // large
    actor, critic = probes[0].observe()
    sizes = transition_sizes(actor.shape[1], critic.shape[1], probes[0].action_size)
    return WorldCost(max(measured, state_row), where, sizes)


def require_training_memory(
    task: Task,
    config: TD3Config,
    backend: Backend,
    model: mujoco.MjModel,
    sim_device: str | None,
    learner_device: torch.device,
    eval_worlds: int,
    expert_transitions: int,
) -> None:
    """Raise `InsufficientMemory` if the run's worlds and buffers would not fit in the free
    memory of their devices; the message gives each part and names its setting."""
    worlds = config.num_envs + eval_worlds
    if worlds <= CHECK_FROM_WORLDS:
        return
    cost = measure_world(task, backend, model, sim_device)
    transition = buffer_bytes(1, cost.sizes)
    parts = [
        (cost.device, worlds * cost.bytes_per_world,
         f"num_envs={config.num_envs:,} (+ {eval_worlds:,} evaluation) worlds x {_size(cost.bytes_per_world)}"),
        (_on(learner_device), config.buffer_size * transition,
         f"buffer_size={config.buffer_size:,} transitions x {transition} B"),
        (_on(learner_device), expert_transitions * transition,
         f"{expert_transitions:,} expert (and recovery) transitions"),
    ]  # fmt: skip
    for device in dict.fromkeys(device for device, _, _ in parts):
        here = [(needed, what) for where, needed, what in parts if where == device and needed]
        needed = sum(count for count, _ in here)
        available = memory.free_bytes(device)
        if needed > available:
            listing = "; ".join(f"{what} = {_size(count)}" for count, what in here)
            raise InsufficientMemory(
                f"training needs about {_size(needed)} on {device}, more than the {_size(available)} free "
                f"there ({listing}): lower num_envs or buffer_size"
            )
