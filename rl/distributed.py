"""Data-parallel TD3 learners through torch.distributed, one process per GPU (torchrun).

Each rank steps its own environments into its own online buffer and samples its own
batches (the expert buffer is replicated); gradients are averaged before every optimiser
step, so the networks stay identical. Observation statistics are gathered from every
rank, so the normalisers stay identical too. Rank 0 evaluates, logs and checkpoints;
the decisions that must agree (expert phase-out, stopping) are broadcast from it.
Single-process training uses `SINGLE`, where every call is a no-op.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn


@dataclass(frozen=True)
class Group:
    rank: int = 0
    world_size: int = 1

    @property
    def active(self) -> bool:
        return self.world_size > 1

    @property
    def leader(self) -> bool:
        return self.rank == 0

    def average_gradients(self, module: nn.Module) -> None:
        """All-reduce every gradient of `module` as one flat buffer, divided by the ranks."""
        if not self.active:
            return
        grads = [p.grad for p in module.parameters() if p.grad is not None]
        flat = torch.cat([g.flatten() for g in grads])
        dist.all_reduce(flat)
        flat /= self.world_size
        offset = 0
        for grad in grads:
            grad.copy_(flat[offset : offset + grad.numel()].view_as(grad))
            offset += grad.numel()

    def broadcast_module(self, module: nn.Module) -> None:
        """Rank 0's parameters and buffers everywhere (start and resume)."""
        if not self.active:
            return
        for tensor in [*module.parameters(), *module.buffers()]:
            dist.broadcast(tensor.data, src=0)

    def gather_rows(self, rows: torch.Tensor) -> torch.Tensor:
        """Every rank's rows, concatenated in rank order (same shape on every rank)."""
        if not self.active:
            return rows
        parts = [torch.empty_like(rows) for _ in range(self.world_size)]
        dist.all_gather(parts, rows.contiguous())
        return torch.cat(parts)

    def broadcast_value(self, value: float, device: torch.device) -> float:
        """Rank 0's value (a success rate, a stop flag) on every rank."""
        if not self.active:
            return value
        tensor = torch.tensor([float(value)], device=device)
        dist.broadcast(tensor, src=0)
        return float(tensor.item())


SINGLE = Group()


def from_torchrun() -> tuple[Group, str | None]:
    """The process group torchrun describes in the environment, and this rank's device
    (`cuda:<LOCAL_RANK>` where there are GPUs, else None for the CPU and gloo)."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size == 1:
        return SINGLE, None
    rank, local_rank = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
    if torch.cuda.is_available():
        device = f"cuda:{local_rank}"
        torch.cuda.set_device(local_rank)
        dist.init_process_group("nccl", device_id=torch.device(device))
    else:
        device = None
        dist.init_process_group("gloo")
    return Group(rank=rank, world_size=world_size), device
