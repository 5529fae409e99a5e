"""Named frame sensors, the only way tasks and costs read poses (so both backends agree).

`<prefix>_pos`, `<prefix>_quat`, `<prefix>_linvel`, `<prefix>_angvel` of a site, in the
world frame: the base of every robot is `base_*`, objects use their body name.
"""

from __future__ import annotations

import mujoco

FRAME_SENSORS = {
    "pos": mujoco.mjtSensor.mjSENS_FRAMEPOS,
    "quat": mujoco.mjtSensor.mjSENS_FRAMEQUAT,
    "linvel": mujoco.mjtSensor.mjSENS_FRAMELINVEL,
    "angvel": mujoco.mjtSensor.mjSENS_FRAMEANGVEL,
}


def add_frame_sensors(
    spec: mujoco.MjSpec, prefix: str, site: str, kinds: tuple[str, ...] = tuple(FRAME_SENSORS)
) -> None:
    for kind in kinds:
        spec.add_sensor(
            name=f"{prefix}_{kind}", type=FRAME_SENSORS[kind], objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site
        )
