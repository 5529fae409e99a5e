"""A check before a large allocation: does it fit in the device's free memory?

Settings whose product sizes a buffer (a planner's M x K x T, a replay buffer's
capacity) can each be in range while the product cannot be held. Asking first turns
what would be an out-of-memory kill, or minutes of swapping, into an error naming the
settings, before anything is allocated. `used_bytes` measures what an allocation took
where its size cannot be worked out beforehand (a simulator's worlds: `rl.footprint`).
"""

from __future__ import annotations

import ctypes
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


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks",
                     "keepcost")
    ]  # fmt: skip


def _allocated_by_malloc() -> int | None:
    """Bytes this process holds from malloc (glibc's own count), or None without glibc."""
    try:
        mallinfo2 = ctypes.CDLL(None).mallinfo2
    except AttributeError:
        return None
    mallinfo2.restype = _MallInfo2
    info = mallinfo2()
    return info.uordblks + info.hblkhd


def used_bytes(device: torch.device) -> int:
    """Memory in use now, so that a difference of two readings is what the work between
    them took, whichever library allocated it. On CUDA the whole device's (warp's arrays
    included, which torch's allocator does not see); on the CPU what this process holds
    from malloc, touched yet or not (torch, numpy and MuJoCo all allocate there; a freed
    block that is reused does not hide a new allocation, as it would in the resident
    set), else, without glibc, the resident set."""
    if device.type == "cuda":
        free, total = torch.cuda.mem_get_info(device)
        return total - free
    allocated = _allocated_by_malloc()
    if allocated is not None:
        return allocated
    with open("/proc/self/statm") as stream:
        return int(stream.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def require_memory(needed: int, device: torch.device, what: str) -> None:
    """Raise `InsufficientMemory` if `needed` bytes would not fit on `device` now."""
    available = free_bytes(device)
    if needed > available:
        raise InsufficientMemory(
            f"{what} need about {needed / 2**30:,.1f} GiB, more than the {available / 2**30:,.1f} GiB "
            f"free on {device}: lower them"
        )
