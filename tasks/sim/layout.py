"""The layout of one world's state row, shared by both backends.

A row is MuJoCo's `mjSTATE_INTEGRATION` vector: time, qpos, qvel, act, history,
the solver warm start, and every user input (ctrl, applied forces, mocap poses,
userdata), plus plugin state. Carrying the warm start and the inputs is what makes a
restored or broadcast world continue *exactly* as the original would, which the tiled
planner relies on when it restarts K sample worlds from one elite.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION

# Components in the order MuJoCo serialises them (ascending bit).
COMPONENTS: tuple[tuple[str, mujoco.mjtState], ...] = (
    ("time", mujoco.mjtState.mjSTATE_TIME),
    ("qpos", mujoco.mjtState.mjSTATE_QPOS),
    ("qvel", mujoco.mjtState.mjSTATE_QVEL),
    ("act", mujoco.mjtState.mjSTATE_ACT),
    ("history", mujoco.mjtState.mjSTATE_HISTORY),
    ("qacc_warmstart", mujoco.mjtState.mjSTATE_WARMSTART),
    ("ctrl", mujoco.mjtState.mjSTATE_CTRL),
    ("qfrc_applied", mujoco.mjtState.mjSTATE_QFRC_APPLIED),
    ("xfrc_applied", mujoco.mjtState.mjSTATE_XFRC_APPLIED),
    ("eq_active", mujoco.mjtState.mjSTATE_EQ_ACTIVE),
    ("mocap_pos", mujoco.mjtState.mjSTATE_MOCAP_POS),
    ("mocap_quat", mujoco.mjtState.mjSTATE_MOCAP_QUAT),
    ("userdata", mujoco.mjtState.mjSTATE_USERDATA),
    ("plugin_state", mujoco.mjtState.mjSTATE_PLUGIN),
    ("plastic", mujoco.mjtState.mjSTATE_PLASTIC),
)


@dataclass(frozen=True)
class StateLayout:
    """Where each component of the state row lives: name -> slice."""

    slices: dict[str, slice]
    size: int

    @classmethod
    def of(cls, model: mujoco.MjModel) -> StateLayout:
        slices: dict[str, slice] = {}
        start = 0
        for name, bit in COMPONENTS:
            width = mujoco.mj_stateSize(model, bit)
            slices[name] = slice(start, start + width)
            start += width
        total = mujoco.mj_stateSize(model, STATE_SPEC)
        if start != total:  # a MuJoCo release added a component we do not know
            raise RuntimeError(f"state layout has {start} numbers, MuJoCo says {total}")
        return cls(slices=slices, size=total)

    def width(self, name: str) -> int:
        part = self.slices[name]
        return part.stop - part.start
