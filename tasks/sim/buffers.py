"""Contact and constraint buffer sizes for a scene, and the overflow error.

Classic MuJoCo grows its arena as needed; mujoco_warp allocates fixed per-world
buffers once. Too small and contacts are dropped; too large and every step pays for
the padding. We size them from the scene itself: the larger of (a) every collision
geom resting on the floor at once and (b) three times the peak seen while the scene
settles from its home keyframe. Overflow is still checked after stepping
(`Simulator.check_overflow`), so a scene that outgrows the estimate is reported,
never silently truncated.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

# Contacts MuJoCo's narrow phase can make between a geom of this type and a plane.
_PLANE_CONTACTS = {
    mujoco.mjtGeom.mjGEOM_SPHERE: 1,
    mujoco.mjtGeom.mjGEOM_CAPSULE: 2,
    mujoco.mjtGeom.mjGEOM_ELLIPSOID: 1,
    mujoco.mjtGeom.mjGEOM_CYLINDER: 4,
    mujoco.mjtGeom.mjGEOM_BOX: 4,
    mujoco.mjtGeom.mjGEOM_MESH: 4,
}
PROBE_STEPS = 200
PROBE_MARGIN = 3


class BufferOverflow(RuntimeError):
    """A world needed more contacts or constraint rows than its buffers hold."""


@dataclass(frozen=True)
class BufferSizes:
    nconmax: int
    """Contacts per world (mujoco_warp pools them over worlds: naconmax = nworld * nconmax)."""
    njmax: int
    """Constraint rows per world."""


def _rows_per_contact(model: mujoco.MjModel) -> int:
    condim = int(model.geom_condim.max()) if model.ngeom else 1
    if model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC:
        return condim
    return max(1, 2 * (condim - 1))


def _floor_bound(model: mujoco.MjModel) -> int:
    """Contacts if every geom that moves and collides lay on the floor at once."""
    collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    moves = model.body_weldid[model.geom_bodyid] != 0
    total = 0
    for geom in np.flatnonzero(collides & moves):
        total += _PLANE_CONTACTS.get(mujoco.mjtGeom(model.geom_type[geom]), 4)
    return total


def _probe_peak(model: mujoco.MjModel) -> tuple[int, int]:
    """Peak (ncon, nefc) while the scene settles from its first keyframe."""
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    peak_contacts = peak_rows = 0
    for _ in range(PROBE_STEPS):
        mujoco.mj_step(model, data)
        peak_contacts = max(peak_contacts, data.ncon)
        peak_rows = max(peak_rows, data.nefc)
    return peak_contacts, peak_rows


def buffer_sizes(model: mujoco.MjModel) -> BufferSizes:
    peak_contacts, peak_rows = _probe_peak(model)
    nconmax = max(_floor_bound(model), PROBE_MARGIN * peak_contacts, 8)
    non_contact_rows = model.njnt + 6 * model.neq + model.ntendon  # limits, equalities
    njmax = max(nconmax * _rows_per_contact(model) + non_contact_rows, PROBE_MARGIN * peak_rows)
    return BufferSizes(nconmax=int(nconmax), njmax=int(njmax))
