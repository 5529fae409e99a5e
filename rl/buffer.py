"""Replay storage as preallocated tensors on the learner's device.

`ReplayBuffer` is the online ring buffer; `ExpertBuffer` holds an SMPC dataset (the
expert data, or recovery data kept apart), sampled uniformly. All yield the same batch
layout, so mixing is a concatenation: `MixedReplay` draws an update's batch from them.
Terminated and truncated are kept apart: only termination stops the bootstrap.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from rl.config import TD3Config
from rl.nstep import OUTPUT as FIELDS
from tasks.memory import require_memory


def transition_sizes(actor_size: int, critic_size: int, action_size: int) -> dict[str, int]:
    """The online buffer's fields and their widths (0: a scalar per transition)."""
    return {
        "actor_obs": actor_size, "critic_obs": critic_size, "action": action_size, "reward": 0,
        "next_actor_obs": actor_size, "next_critic_obs": critic_size, "terminated": 0, "discount": 0,
    }  # fmt: skip


def buffer_bytes(capacity: int, sizes: dict[str, int]) -> int:
    """What a buffer of `capacity` transitions of these fields allocates (float32)."""
    return 4 * capacity * sum(max(size, 1) for size in sizes.values())


class ReplayBuffer:
    def __init__(self, capacity: int, sizes: dict[str, int], device: torch.device) -> None:
        require_memory(buffer_bytes(capacity, sizes), torch.device(device), f"buffer_size={capacity:,} transitions")
        self.capacity = capacity
        self.device = device
        self.data = {
            name: torch.zeros((capacity, size) if size else (capacity,), device=device) for name, size in sizes.items()
        }
        self.position = 0
        self.size = 0
        self._size_on_device = torch.zeros((), dtype=torch.long, device=device)

    def add(self, batch: dict[str, torch.Tensor]) -> None:
        n = next(iter(batch.values())).shape[0]
        index = (self.position + torch.arange(n, device=self.device)) % self.capacity
        for name, tensor in self.data.items():
            tensor[index] = batch[name].to(tensor)
        self.position = (self.position + n) % self.capacity
        self.size = min(self.size + n, self.capacity)
        self._size_on_device.fill_(self.size)

    def sample(self, n: int, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """Uniform over what is stored. A CUDA generator draws the indices on the GPU, so
        sampling never waits for it; a CPU generator keeps CPU runs reproducible."""
        device = generator.device if generator is not None else torch.device("cpu")
        index = torch.randint(0, self.size, (n,), generator=generator, device=device).to(self.device)
        return {name: tensor[index] for name, tensor in self.data.items()}

    def sample_in_graph(self, n: int) -> dict[str, torch.Tensor]:
        """Uniform over what is stored when replayed, not when captured: the count is read
        from a device scalar, the indices from CUDA's default generator (graph-safe)."""
        index = (torch.rand(n, device=self.device) * self._size_on_device).long()
        index = torch.minimum(index, self._size_on_device - 1)
        return {name: tensor[index] for name, tensor in self.data.items()}

    def state_dict(self) -> dict:
        return {"data": {k: v[: self.size].cpu() for k, v in self.data.items()}, "position": self.position}

    def load_state_dict(self, state: dict) -> None:
        size = next(iter(state["data"].values())).shape[0]
        for name, tensor in self.data.items():
            tensor[:size] = state["data"][name].to(tensor)
        self.size = size
        self._size_on_device.fill_(size)
        self.position = state["position"]


class ExpertBuffer(ReplayBuffer):
    """The expert dataset, loaded once (the paper replicates it on every learner)."""

    def __init__(self, replay: dict[str, torch.Tensor], device: torch.device) -> None:
        """`replay`: the dataset's transitions in the learner's layout (see rl.nstep), with
        `return_to_go` kept when given."""
        names = [*FIELDS, "return_to_go"] if "return_to_go" in replay else list(FIELDS)
        sizes = {name: (replay[name].shape[1] if replay[name].dim() > 1 else 0) for name in names}
        super().__init__(len(replay["reward"]), sizes, device)
        self.add({name: replay[name].float() for name in names})


class MixedReplay:
    """An update's batch of `batch_size` transitions: from the online buffer alone, or,
    while expert mixing is on, a share `expert_fraction` of it from the expert buffer.
    A recovery buffer (the teacher from the policy's own states), where kept apart, gives
    its `recovery_fraction` of every batch for the whole run: it is the data for the
    states the policy reaches late in training, after the expert data has gone.
    The trainer fills the buffers and decides when mixing ends; the agent samples."""

    def __init__(
        self,
        online: ReplayBuffer,
        expert: ExpertBuffer | None,
        config: TD3Config,
        recovery: ExpertBuffer | None = None,
    ) -> None:
        self.online = online
        self.expert = expert
        self.recovery = recovery
        self.batch_size = config.batch_size
        self.expert_rows = config.expert_rows
        self.recovery_rows = config.recovery_rows if recovery is not None else 0
        self.return_floor = config.expert_return_floor

    def sample(self, mixing: bool, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        return self._draw(mixing, lambda source, n: source.sample(n, generator))

    def sample_in_graph(self, mixing: bool) -> dict[str, torch.Tensor]:
        """Drawn as a captured graph must draw (see `ReplayBuffer.sample_in_graph`)."""
        return self._draw(mixing, lambda source, n: source.sample_in_graph(n))

    def _draw(self, mixing: bool, draw: Callable[[ReplayBuffer, int], dict[str, torch.Tensor]]) -> dict:
        expert_size = self.expert_rows if mixing else 0
        online_size = self.batch_size - expert_size - self.recovery_rows
        sources = [(self.online, online_size), (self.expert, expert_size), (self.recovery, self.recovery_rows)]
        parts = [draw(source, n) for source, n in sources if n > 0]
        if self.return_floor and online_size > 0:  # online returns are not known
            parts[0]["return_to_go"] = torch.full_like(parts[0]["reward"], -torch.inf)
        return parts[0] if len(parts) == 1 else {key: torch.cat([part[key] for part in parts]) for key in parts[0]}
