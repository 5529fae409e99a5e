"""The simulator seam: `nworld` copies of one scene stepped together, as torch tensors.

Everything above this line (low-level controllers, costs, planner, learner) sees only
this interface, so the same code runs on classic MuJoCo (CPU) and on mujoco_warp (GPU).
Tensors are shaped (nworld, ...) on `device`; their dtype is the engine's (float64 on
the CPU backend, float32 on warp). `qpos`, `qvel` and `ctrl` are live views: writing
them changes the simulation. `sensordata` is refreshed by `step` (as `mj_step` does:
it describes the state before the last substep) and by `forward`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import TypeVar

import mujoco
import numpy as np
import torch

from tasks.sim.buffers import BufferOverflow
from tasks.sim.layout import STATE_SPEC, StateLayout

Result = TypeVar("Result")

Worlds = torch.Tensor | Sequence[int] | slice | None

# Model parameters each world may hold its own value of (domain randomisation).
PER_WORLD_FIELDS = ("body_mass", "body_inertia", "geom_size", "geom_friction")


class Simulator(ABC):
    """A batch of worlds of one compiled model."""

    backend: str
    model: mujoco.MjModel
    nworld: int
    device: torch.device
    dtype: torch.dtype
    layout: StateLayout
    time: torch.Tensor
    qpos: torch.Tensor
    qvel: torch.Tensor
    ctrl: torch.Tensor
    sensordata: torch.Tensor
    model_fields: dict[str, torch.Tensor]
    """Per-world model parameters, (nworld, ...) views: write them, then `refresh_constants`."""

    def __init__(self, model: mujoco.MjModel, nworld: int) -> None:
        if nworld < 1:
            raise ValueError(f"nworld={nworld} must be >= 1")
        self.model = model
        self.nworld = nworld
        self.layout = StateLayout.of(model)

    # --- what each backend provides -------------------------------------------------
    @abstractmethod
    def get_state(self, worlds: Worlds = None) -> torch.Tensor:
        """State rows (n, layout.size) of the chosen worlds (a copy)."""

    @abstractmethod
    def set_state(self, states: torch.Tensor, worlds: Worlds = None) -> None:
        """Overwrite the chosen worlds' full state; call `forward` to refresh sensors."""

    @abstractmethod
    def step(self, nsubsteps: int = 1) -> None:
        """Advance every world by `nsubsteps` physics steps."""

    @abstractmethod
    def forward(self) -> None:
        """Recompute derived quantities (sensors, contacts) at the current state."""

    @abstractmethod
    def overflow(self) -> torch.Tensor:
        """(nworld,) bool: worlds whose contact/constraint buffers overflowed since reset."""

    def unstable(self) -> torch.Tensor:
        """(nworld,) bool: worlds whose physics went unstable since reset. Here a non-finite
        state; a backend that repairs such a world itself (classic MuJoCo) says so instead."""
        return ~(torch.isfinite(self.qpos).all(dim=1) & torch.isfinite(self.qvel).all(dim=1))

    @abstractmethod
    def clear_overflow(self, worlds: Worlds = None) -> None:
        """Forget past overflows and instabilities of the chosen worlds (after they were reset)."""

    @abstractmethod
    def refresh_constants(self) -> None:
        """Recompute what MuJoCo derives from `model_fields` (subtree masses, bounds, ...)."""

    @abstractmethod
    def synchronize(self) -> None:
        """Wait until queued device work is done (before timing or reading on the host)."""

    def capture(self, work: Callable[[], Result]) -> Callable[[], Result]:
        """A replayable form of `work`, a step of torch and simulator calls on fixed tensors.

        Where launches cost more than the work (CUDA), a backend records `work` once and
        replays the recording; the replay returns the same output tensors each time, with
        fresh contents. `work` must then read its inputs from tensors it does not replace
        and must not synchronise with the host. Here, on the host, it simply runs."""
        return work

    def fused(self, work: Callable[..., Result]) -> Callable[..., Result]:
        """`work`, a torch-only part of a step (no simulator call), in the form this backend
        runs fastest: as it is here and on CUDA (where `capture` records the whole step);
        compiled by the CPU backend where asked (`MujocoSimulator.fused`)."""
        return work

    # --- shared behaviour --------------------------------------------------------------
    def indices(self, worlds: Worlds) -> torch.Tensor:
        """World indices as a long tensor on `device`, checked against nworld."""
        if worlds is None:
            return torch.arange(self.nworld, device=self.device)
        if isinstance(worlds, slice):
            return torch.arange(self.nworld, device=self.device)[worlds]
        index = torch.as_tensor(worlds, dtype=torch.long, device=self.device).reshape(-1)
        if index.numel() and (int(index.min()) < 0 or int(index.max()) >= self.nworld):
            raise IndexError(f"world indices must lie in [0, {self.nworld - 1}]")
        return index

    def broadcast(self, source: Worlds, destination: Worlds) -> None:
        """Copy the state of `source` worlds onto `destination` worlds: the tiling primitive.

        `source` has one world per destination, or a single world for all of them.
        """
        src, dst = self.broadcast_pairs(source, destination)
        self.set_state(self.get_state(src), dst)

    def broadcast_pairs(self, source: Worlds, destination: Worlds) -> tuple[torch.Tensor, torch.Tensor]:
        """(source, destination) index tensors of equal length, one source expanded to all."""
        src = self.indices(source)
        dst = self.indices(destination)
        if src.numel() == 1:
            src = src.expand(dst.numel())
        if src.numel() != dst.numel():
            raise ValueError(f"broadcast needs 1 or {dst.numel()} source worlds, got {src.numel()}")
        return src, dst

    def keyframe_state(self, key: int | str = 0) -> torch.Tensor:
        """The state row of one of the model's keyframes, with its controls."""
        data = mujoco.MjData(self.model)
        key_id = key if isinstance(key, int) else mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, key)
        if not 0 <= key_id < self.model.nkey:
            raise ValueError(f"keyframe {key!r} not in the model ({self.model.nkey} keyframes)")
        mujoco.mj_resetDataKeyframe(self.model, data, key_id)
        row = np.empty(self.layout.size)
        mujoco.mj_getState(self.model, data, row, STATE_SPEC)
        return torch.as_tensor(row, dtype=self.dtype, device=self.device)

    def reset(self, worlds: Worlds = None, key: int | str = 0) -> None:
        """Put the chosen worlds at a keyframe (the model's home pose by convention)."""
        index = self.indices(worlds)
        row = self.keyframe_state(key) if self.model.nkey else self._default_state()
        self.set_state(row.expand(index.numel(), -1), index)
        self.clear_overflow(index)
        self.forward()

    def _default_state(self) -> torch.Tensor:
        data = mujoco.MjData(self.model)
        row = np.empty(self.layout.size)
        mujoco.mj_getState(self.model, data, row, STATE_SPEC)
        return torch.as_tensor(row, dtype=self.dtype, device=self.device)

    def check_overflow(self) -> None:
        """Raise `BufferOverflow` naming the worlds whose buffers overflowed."""
        flagged = torch.nonzero(self.overflow()).flatten().tolist()
        if flagged:
            shown = ", ".join(map(str, flagged[:8])) + (" ..." if len(flagged) > 8 else "")
            raise BufferOverflow(
                f"{self.backend}: contact/constraint buffers overflowed in {len(flagged)} of "
                f"{self.nworld} worlds ({shown}); {self._overflow_hint()}"
            )

    def _overflow_hint(self) -> str:
        return "results of those worlds are invalid"
