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
from tasks.robots.base import Robot
from tasks.robots.g1_robot import G1Robot
from tasks.robots.spot_robot import SpotRobot


def _with_home(spec: mujoco.MjSpec, robot: Robot) -> mujoco.MjModel:
    """Compile with a `home` keyframe: the robot standing, objects where the spec put them."""
    qpos, ctrl = robot.home(spec.compile())
    spec.add_key(name="home", qpos=qpos.tolist(), ctrl=ctrl.tolist())
    return spec.compile()


def spot_scene() -> mujoco.MjModel:
    """Spot alone on a flat floor."""
    spec = SpotRobot().spec()
    return _with_home(spec, SpotRobot())


def spot_box_scene(box_distance: float = 1.5) -> mujoco.MjModel:
    spec = SpotRobot().spec()
    objects.add_box(spec, (box_distance, 0.0))
    return _with_home(spec, SpotRobot())


def spot_tire_scene(tire_distance: float = 1.5, upright: bool = False) -> mujoco.MjModel:
    spec = SpotRobot().spec()
    objects.add_tire(spec, (tire_distance, 0.0), upright=upright)
    return _with_home(spec, SpotRobot())


def g1_scene() -> mujoco.MjModel:
    """Unitree G1 alone on a flat floor."""
    spec = G1Robot().spec()
    return _with_home(spec, G1Robot())


def g1_box_scene(box_distance: float = 1.0) -> mujoco.MjModel:
    spec = G1Robot().spec()
    objects.add_box(spec, (box_distance, 0.0))
    return _with_home(spec, G1Robot())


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
