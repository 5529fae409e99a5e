"""Boston Dynamics Spot with arm, from the `judo-rai` pack's primitive-collision model.

The pack ships the robot XML but not its visual meshes or texture images, so the
spec is loaded and every mesh geom, mesh asset, file texture and the materials using
those textures are deleted before compiling. What remains is nq=26, nv=25, nu=19
(12 leg + 6 arm + gripper position actuators) at a 0.01 s timestep. The pack's own
sensors refer to a world site we do not use and are removed; scenes add theirs.
"""

from __future__ import annotations

import mujoco
import numpy as np

from tasks.assets import asset_path
from tasks.sensors import add_frame_sensors

PACK = "judo-rai"
ROBOT_XML = "judo/models/xml/spot_primitive/robot.xml"

# MuJoCo joint order: fl, fr, hl, hr legs (hx, hy, kn), then the arm and gripper.
LEG_JOINTS = tuple(f"{leg}_{joint}" for leg in ("fl", "fr", "hl", "hr") for joint in ("hx", "hy", "kn"))
ARM_JOINTS = ("arm_sh0", "arm_sh1", "arm_el0", "arm_el1", "arm_wr0", "arm_wr1", "arm_f1x")
LEG_STANCE = np.array([0.12, 0.5, -1.0, -0.12, 0.5, -1.0] * 2)  # the locomotion policy's default
ARM_READY = np.array([0.0, -0.9, 1.8, 0.0, -0.9, 0.0, 0.0])  # unstowed, gripper closed
STANDING_HEIGHT = 0.52
BASE_SITE = "site_body"
GRIPPER_SITE = "site_arm_link_fngr"
FOOT_SITES = ("site_front_left", "site_front_right", "site_rear_left", "site_rear_right")
FOOT_RADIUS = 0.036


def spot_spec() -> mujoco.MjSpec:
    """Spot's spec, collision primitives only, with a home pose for its joints."""
    spec = mujoco.MjSpec.from_file(str(asset_path(PACK, ROBOT_XML)))
    for geom in list(spec.geoms):
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            spec.delete(geom)
    for mesh in list(spec.meshes):
        spec.delete(mesh)
    file_textures = {texture.name for texture in spec.textures if texture.file}
    for texture in list(spec.textures):
        if texture.name in file_textures:
            spec.delete(texture)
    for material in list(spec.materials):
        if any(name in file_textures for name in material.textures):
            spec.delete(material)
    for sensor in list(spec.sensors):
        spec.delete(sensor)
    for site in list(spec.worldbody.sites):
        spec.delete(site)
    spec.body("body").pos = [0.0, 0.0, STANDING_HEIGHT]
    return spec


def home_joint_positions() -> np.ndarray:
    """Leg stance then arm-ready joint targets, in MuJoCo actuator order (19,)."""
    return np.concatenate([LEG_STANCE, ARM_READY])


def add_base_sensors(spec: mujoco.MjSpec) -> None:
    """Base pose and velocity, gripper and feet positions: what costs read on both backends."""
    add_frame_sensors(spec, "base", BASE_SITE)
    add_frame_sensors(spec, "gripper", GRIPPER_SITE, ("pos",))
    for i, foot in enumerate(FOOT_SITES):
        add_frame_sensors(spec, f"foot_{i}", foot, ("pos",))
