"""Simulator backends behind one interface (`Simulator`), chosen by name.

`mujoco` is classic MuJoCo on CPU threads (the embedded default); `warp` is
mujoco_warp, on CUDA when present. Both take the same compiled `MjModel`.
"""

from __future__ import annotations

from typing import Literal

import mujoco

from tasks.sim.base import Simulator, Worlds
from tasks.sim.buffers import BufferOverflow, BufferSizes, buffer_sizes
from tasks.sim.layout import StateLayout

Backend = Literal["mujoco", "warp"]
BACKENDS: tuple[Backend, ...] = ("mujoco", "warp")


def make_simulator(
    model: mujoco.MjModel,
    backend: Backend = "mujoco",
    nworld: int = 1,
    *,
    nthread: int | None = None,
    device: str | None = None,
    sizes: BufferSizes | None = None,
    compile_fused: bool = False,
) -> Simulator:
    """Build `nworld` worlds of `model` on a backend (warp is imported only when asked for).
    `compile_fused` (mujoco only): `Simulator.fused` compiles the step parts it is given
    with `torch.compile`; warp records whole steps as CUDA graphs (`capture`) instead."""
    if backend == "mujoco":
        from tasks.sim.mujoco_backend import MujocoSimulator

        return MujocoSimulator(model, nworld, nthread=nthread, compile_fused=compile_fused)
    if compile_fused:
        raise ValueError("compiled steps are for the mujoco backend; warp records each step as a CUDA graph")
    if backend == "warp":
        from tasks.sim.warp_backend import WarpSimulator

        return WarpSimulator(model, nworld, device=device, sizes=sizes)
    raise ValueError(f"backend={backend!r} must be one of {', '.join(BACKENDS)}")


__all__ = [
    "BACKENDS",
    "Backend",
    "BufferOverflow",
    "BufferSizes",
    "Simulator",
    "StateLayout",
    "Worlds",
    "buffer_sizes",
    "make_simulator",
]
