"""Unitree G1 (29 DoF), from the `holosoma` pack, compiled through the pack's plane scene.

The robot XML's foot contact pairs name the scene's floor, so the spec is loaded from
`scenes/scene_g1_29dof_wbt_plane.xml`. The locomotion policy was trained at 200 Hz
physics (0.005 s) with PD torques recomputed every physics step; we express that PD
as MuJoCo position-style actuators (force = kp (target - q) - kd qdot, clipped to each
joint's effort limit), so the engine recomputes it every substep on both backends and
the controller only writes targets at 50 Hz. The gains are the policy's own (its ONNX
metadata) for legs and waist; the arms get the stiffer gains that let them follow
high-level commands, plus gravity compensation on their links.
"""

from __future__ import annotations

import json

import mujoco
import numpy as np
import onnx

from tasks.assets import asset_path
from tasks.sensors import add_frame_sensors

PACK = "holosoma"
POLICY_PACK = "holosoma-inference"
SCENE_XML = "holosoma/data/robots/g1/scenes/scene_g1_29dof_wbt_plane.xml"
POLICY_ONNX = "holosoma_inference/models/loco/g1_29dof/ppo_g1_29dof.onnx"
TIMESTEP = 0.005
ARM_KP = 40.0
ARM_KD = 2.0
# Joint order of the policy and of the model's actuators.
LEG_AND_WAIST = slice(0, 15)
ARMS = slice(15, 29)
DEFAULT_JOINTS = np.array(
    [-0.312, 0.0, 0.0, 0.669, -0.363, 0.0] * 2  # left leg, right leg
    + [0.0, 0.0, 0.0]  # waist
    + [0.2, 0.2, 0.0, 0.6, 0.0, 0.0, 0.0]  # left arm
    + [0.2, -0.2, 0.0, 0.6, 0.0, 0.0, 0.0]  # right arm
)
ARM_ROOT_BODIES = ("left_shoulder_pitch_link", "right_shoulder_pitch_link")
BASE_SITE = "pelvis"
TORSO_BODY = "torso_link"
HAND_SITES = ("left_palm", "right_palm")
SOLE_RADIUS = 0.01  # the capsules under the feet


def policy_metadata() -> dict[str, list]:
    """dof_names, kp and kd as the policy's ONNX file states them."""
    model = onnx.load(str(asset_path(POLICY_PACK, POLICY_ONNX)), load_external_data=False)
    properties = {prop.key: prop.value for prop in model.metadata_props}
    return {key: json.loads(properties[key]) for key in ("dof_names", "kp", "kd")}


def _subtree(spec: mujoco.MjSpec, root: str) -> list[mujoco.MjsBody]:
    bodies = [spec.body(root)]
    for body in bodies:
        bodies.extend(body.bodies)
    return bodies


def g1_spec() -> mujoco.MjSpec:
    """G1 on a plane, PD actuators with the policy's gains, home keyframe added by scenes."""
    spec = mujoco.MjSpec.from_file(str(asset_path(PACK, SCENE_XML)))
    spec.option.timestep = TIMESTEP
    metadata = policy_metadata()
    kp = np.array(metadata["kp"])
    kd = np.array(metadata["kd"])
    kp[ARMS] = ARM_KP
    kd[ARMS] = ARM_KD
    actuated = [actuator.target for actuator in spec.actuators]
    if actuated != metadata["dof_names"]:
        raise RuntimeError(f"G1 actuators {actuated} do not follow the policy's joint order")
    for actuator, gain, damping in zip(spec.actuators, kp, kd, strict=True):
        actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        actuator.gainprm[0] = gain
        actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        actuator.biasprm[:3] = [0.0, -gain, -damping]
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for root in ARM_ROOT_BODIES:
        for body in _subtree(spec, root):
            body.gravcomp = 1.0
    for sensor in list(spec.sensors):
        spec.delete(sensor)
    return spec


def add_base_sensors(spec: mujoco.MjSpec) -> None:
    add_frame_sensors(spec, "base", BASE_SITE)
    add_frame_sensors(spec, "left_hand", HAND_SITES[0], ("pos",))
    add_frame_sensors(spec, "right_hand", HAND_SITES[1], ("pos",))
    spec.add_sensor(
        name="torso_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS, objtype=mujoco.mjtObj.mjOBJ_BODY, objname=TORSO_BODY
    )
