"""Compiled scenes of a robot and an object, each with a `home` keyframe.

The benchmark and backend-agreement tests use these; the paper tasks build on them.
`home` stands the robot on its feet in the stance pose with position targets equal to
that pose, and rests the object on the floor in front of it.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from tasks import objects
from tasks.robots import g1, spot

FOOT_RADIUS = 0.036
G1_SOLE_RADIUS = 0.01  # the capsules under G1's feet


def _spot_home(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """Compile with a `home` keyframe whose feet touch the floor."""
    model = spec.compile()
    data = mujoco.MjData(model)
    joints = spot.home_joint_positions()
    data.qpos[7 : 7 + joints.size] = joints
    mujoco.mj_kinematics(model, data)
    foot_heights = [data.site(name).xpos[2] for name in spot.FOOT_SITES]
    qpos = data.qpos.copy()
    qpos[2] -= min(foot_heights) - FOOT_RADIUS
    spec.add_key(name="home", qpos=qpos.tolist(), ctrl=joints.tolist())
    return spec.compile()


def spot_scene() -> mujoco.MjModel:
    """Spot alone on a flat floor."""
    spec = spot.spot_spec()
    spot.add_base_sensors(spec)
    return _spot_home(spec)


def spot_box_scene(box_distance: float = 1.5) -> mujoco.MjModel:
    spec = spot.spot_spec()
    spot.add_base_sensors(spec)
    objects.add_box(spec, (box_distance, 0.0))
    return _spot_home(spec)


def spot_tire_scene(tire_distance: float = 1.5, upright: bool = False) -> mujoco.MjModel:
    spec = spot.spot_spec()
    spot.add_base_sensors(spec)
    objects.add_tire(spec, (tire_distance, 0.0), upright=upright)
    return _spot_home(spec)


def _g1_home(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """Compile with a `home` keyframe: default joints, soles on the floor, targets = pose."""
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[7 : 7 + g1.DEFAULT_JOINTS.size] = g1.DEFAULT_JOINTS
    mujoco.mj_kinematics(model, data)
    soles = [i for i in range(model.ngeom) if "foot" in model.geom(i).name]
    qpos = data.qpos.copy()
    qpos[2] -= min(data.geom_xpos[i][2] for i in soles) - G1_SOLE_RADIUS
    spec.add_key(name="home", qpos=qpos.tolist(), ctrl=g1.DEFAULT_JOINTS.tolist())
    return spec.compile()


def g1_scene() -> mujoco.MjModel:
    """Unitree G1 alone on a flat floor."""
    spec = g1.g1_spec()
    g1.add_base_sensors(spec)
    return _g1_home(spec)


def g1_box_scene(box_distance: float = 1.0) -> mujoco.MjModel:
    spec = g1.g1_spec()
    g1.add_base_sensors(spec)
    objects.add_box(spec, (box_distance, 0.0))
    return _g1_home(spec)


SCENES: dict[str, Callable[[], mujoco.MjModel]] = {
    "spot": spot_scene,
    "g1": g1_scene,
    "g1_box": g1_box_scene,
    "spot_box": spot_box_scene,
    "spot_tire": spot_tire_scene,
}


def build_scene(name: str) -> mujoco.MjModel:
    try:
        return SCENES[name]()
    except KeyError:
        raise ValueError(f"scene={name!r} must be one of {', '.join(SCENES)}") from None


def home_controls(model: mujoco.MjModel) -> np.ndarray:
    return model.key("home").ctrl.copy()
