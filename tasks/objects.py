"""Objects the robots manipulate, built procedurally (the packs' tire needs missing meshes).

Sizes and masses are the paper's hardware objects (Appendix D): a 0.5 m, 1.2 kg box
and a tire of radius 0.33 m, width 0.34 m, 14.3 kg. The tire is a ring of box
segments, which collide cheaply on both backends.
"""

from __future__ import annotations

import math

import mujoco

from tasks.sensors import add_frame_sensors

BOX_SIZE = 0.5
BOX_MASS = 1.2
TIRE_RADIUS = 0.33
TIRE_WIDTH = 0.34
TIRE_MASS = 14.3
TIRE_SEGMENTS = 16
TIRE_TREAD = 0.1  # radial thickness of the ring
OBJECT_FRICTION = (0.7, 0.005, 0.0001)


def add_object_sensors(spec: mujoco.MjSpec, body: str) -> None:
    add_frame_sensors(spec, body, f"{body}_site", ("pos", "quat", "linvel"))


def add_box(
    spec: mujoco.MjSpec, pos: tuple[float, float], size: float = BOX_SIZE, mass: float = BOX_MASS
) -> mujoco.MjsBody:
    """A free cube resting on the floor at planar position `pos`."""
    half = size / 2
    body = spec.worldbody.add_body(name="box", pos=[pos[0], pos[1], half])
    body.add_freejoint(name="box_joint")
    body.add_geom(
        name="box_geom",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half, half, half],
        mass=mass,
        friction=list(OBJECT_FRICTION),
        rgba=[0.6, 0.35, 0.15, 1.0],
    )
    body.add_site(name="box_site")
    add_object_sensors(spec, "box")
    return body


def add_tire(
    spec: mujoco.MjSpec, pos: tuple[float, float], upright: bool = False, mass: float = TIRE_MASS
) -> mujoco.MjsBody:
    """A free tire: lying flat (axis vertical) or upright (axis along world y)."""
    height = TIRE_RADIUS if upright else TIRE_WIDTH / 2
    # The ring is built around its local z axis; upright tips that axis onto world y.
    quat = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0] if upright else [1.0, 0.0, 0.0, 0.0]
    body = spec.worldbody.add_body(name="tire", pos=[pos[0], pos[1], height], quat=quat)
    body.add_freejoint(name="tire_joint")
    half_chord = TIRE_RADIUS * math.tan(math.pi / TIRE_SEGMENTS)
    centre_radius = TIRE_RADIUS - TIRE_TREAD / 2
    for i in range(TIRE_SEGMENTS):
        angle = 2 * math.pi * i / TIRE_SEGMENTS
        body.add_geom(
            name=f"tire_segment_{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[TIRE_TREAD / 2, half_chord, TIRE_WIDTH / 2],
            pos=[centre_radius * math.cos(angle), centre_radius * math.sin(angle), 0.0],
            quat=[math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)],
            mass=mass / TIRE_SEGMENTS,
            friction=list(OBJECT_FRICTION),
            rgba=[0.1, 0.1, 0.1, 1.0],
        )
    body.add_site(name="tire_site")
    add_object_sensors(spec, "tire")
    return body
