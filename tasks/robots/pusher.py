"""A planar pusher: a disc on two slide joints, no legs, no learned low-level policy.

It exists so that the whole pipeline (planning, collection, TD3, export) can be solved
end to end on a CPU in minutes. Its command is the disc's planar velocity, moved by the
same delta action as the legged robots'; velocity actuators track it.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from tasks.robots.base import CommandLimits, Controller, Robot
from tasks.sensors import add_frame_sensors

PUSHER_RADIUS = 0.05
PUSHER_HEIGHT = 0.03
TIMESTEP = 0.01
TRACKING_GAIN = 20.0  # N per (m/s) of velocity error

PUSHER_LIMITS = CommandLimits(
    max_base_velocity=(1.0, 1.0),
    max_base_acceleration=(25.0, 25.0),
    arm_lower=(),
    arm_upper=(),
    max_arm_velocity=1.0,
)


class PusherController(Controller):
    def __init__(self, nworld: int, device: torch.device) -> None:
        super().__init__(PUSHER_LIMITS, torch.zeros(0, device=device), nworld)

    def targets(self, qpos: torch.Tensor, qvel: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        return command

    def recurrent(self) -> list[torch.Tensor]:
        return []


class PlanarPusher(Robot):
    name = "pusher"
    physics_substeps = 2
    limits = PUSHER_LIMITS
    base_body = "pusher"
    base_joint = "pusher_x"  # two slide joints, not a free joint: placed by the task itself
    low_level_controller = "none: velocity actuators track the command"
    part_groups = {"arm": ("pusher",)}  # noqa: RUF012  (class-level constant)

    def spec(self) -> mujoco.MjSpec:
        spec = mujoco.MjSpec()
        spec.option.timestep = TIMESTEP
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1])
        spec.worldbody.add_light(pos=[0, 0, 3], dir=[0, 0, -1])
        body = spec.worldbody.add_body(name="pusher", pos=[0, 0, PUSHER_HEIGHT / 2 + 0.001])
        for axis, name in (((1, 0, 0), "pusher_x"), ((0, 1, 0), "pusher_y")):
            body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(axis), damping=0.1)
            spec.add_actuator(
                name=f"{name}_velocity",
                target=name,
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                gainprm=[TRACKING_GAIN] + [0] * 9,
                biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                biasprm=[0, 0, -TRACKING_GAIN] + [0] * 7,
            )
        body.add_geom(
            name="pusher_geom",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[PUSHER_RADIUS, PUSHER_HEIGHT / 2, 0],
            mass=1.0,
            rgba=[0.2, 0.4, 0.9, 1],
        )
        body.add_site(name="pusher_site")
        add_frame_sensors(spec, "base", "pusher_site")
        return spec

    def home(self, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
        return model.qpos0.copy(), np.zeros(model.nu)

    def controller(self, model: mujoco.MjModel, nworld: int, device: torch.device) -> PusherController:
        return PusherController(nworld, device)
