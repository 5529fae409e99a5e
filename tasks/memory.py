"""A check before a large allocation: does it fit in the device's free memory?

Settings whose product sizes a buffer (a planner's M x K x T, a replay buffer's
capacity) can each be in range while the product cannot be held. Asking first turns
what would be an out-of-memory kill, or minutes of swapping, into an error naming the
settings, before anything is allocated.
"""

from __future__ import annotations

import os

import torch


class InsufficientMemory(ValueError):
    """An allocation the settings ask for is larger than the device's free memory."""


def free_bytes(device: torch.device) -> int:
    """Free memory of `device`: CUDA's own count, else the host's MemAvailable."""
    if device.type == "cuda":
        return torch.cuda.mem_get_info(device)[0]
    try:
        with open("/proc/meminfo") as stream:
            for line in stream:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def require_memory(needed: int, device: torch.device, what: str) -> None:
    """Raise `InsufficientMemory` if `needed` bytes would not fit on `device` now."""
    available = free_bytes(device)
    if needed > available:
        raise InsufficientMemory(
            f"{what} need about {needed / 2**30:,.1f} GiB, more than the {available / 2**30:,.1f} GiB "
            f"free on {device}: lower them"
        )
