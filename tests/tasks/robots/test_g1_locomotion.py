"""G1's frozen locomotion controller: the torch network matches onnxruntime on the pack's
ONNX file, the observation follows holosoma's term order and scales, the gait phase
behaves as holosoma's, and the controller walks G1 for 10 s on both backends while its
arms follow the high-level arm targets."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import onnxruntime
import pytest
import torch

from tasks.assets import asset_path
from tasks.robots import g1
from tasks.robots.g1_locomotion import PHASE_STEP, PHYSICS_SUBSTEPS, G1Locomotion, locomotion_network
from tasks.scenes import build_scene
from tasks.sim import make_simulator

BACKENDS = ["mujoco", pytest.param("warp", marks=pytest.mark.slow)]


@pytest.fixture(scope="module")
def g1_model() -> mujoco.MjModel:
    return build_scene("g1")


def test_network_matches_onnxruntime_on_the_pack_policy() -> None:
    session = onnxruntime.InferenceSession(str(asset_path(g1.POLICY_PACK, g1.POLICY_ONNX)))
    observations = np.random.default_rng(0).normal(size=(32, 100)).astype(np.float32)
    expected = np.concatenate([session.run(None, {"actor_obs": row[None]})[0] for row in observations])
    actual = locomotion_network()(torch.from_numpy(observations)).numpy()
    assert np.abs(actual - expected).max() < 1e-4


def test_model_uses_the_policy_gains_and_effort_limits(g1_model: mujoco.MjModel) -> None:
    metadata = g1.policy_metadata()
    assert g1_model.opt.timestep == pytest.approx(0.005)
    np.testing.assert_allclose(g1_model.actuator_gainprm[:15, 0], metadata["kp"][:15])
    np.testing.assert_allclose(-g1_model.actuator_biasprm[:15, 2], metadata["kd"][:15])
    np.testing.assert_allclose(g1_model.actuator_gainprm[15:, 0], g1.ARM_KP)
    knee = g1_model.joint("left_knee_joint")
    np.testing.assert_allclose(g1_model.jnt_actfrcrange[knee.id], [-139, 139])


def test_observation_terms_are_in_alphabetical_order_with_their_scales(g1_model: mujoco.MjModel) -> None:
    controller = G1Locomotion(g1_model, 1, torch.device("cpu"))
    qpos = torch.as_tensor(g1_model.key("home").qpos)[None].clone()
    qvel = torch.zeros(1, g1_model.nv, dtype=torch.float64)
    qvel[0, 5] = 2.0  # yaw rate
    qvel[0, 6] = 1.0  # left hip pitch velocity
    qpos[0, 7] += 0.1
    controller.last_action[0, 16] = 0.4  # an arm joint the policy asked for
    observation = controller.observation(qpos, qvel, torch.tensor([[0.3, -0.1, 0.2]]))
    assert observation.shape == (1, 100)
    assert float(observation[0, 16]) == pytest.approx(0.4)  # actions first
    assert float(observation[0, 31]) == pytest.approx(0.25 * 2.0)  # base_ang_vel, scaled
    assert float(observation[0, 32]) == pytest.approx(0.2)  # command_ang_vel
    torch.testing.assert_close(observation[0, 33:35], torch.tensor([0.3, -0.1]))  # command_lin_vel
    torch.testing.assert_close(observation[0, 35:37], torch.tensor([1.0, -1.0]))  # cos of [0, pi]
    assert float(observation[0, 37]) == pytest.approx(0.1, abs=1e-6)  # dof_pos
    assert float(observation[0, 37 + 16]) == pytest.approx(0.25 * 0.4)  # arm: its own commanded posture
    assert float(observation[0, 66]) == pytest.approx(0.05)  # dof_vel, scaled
    torch.testing.assert_close(observation[0, 95:98], torch.tensor([0.0, 0.0, -1.0]))  # projected gravity
    torch.testing.assert_close(observation[0, 98:100], torch.tensor([0.0, 0.0]), atol=1e-6, rtol=0)  # sin


def test_gait_phase_advances_holds_while_standing_and_restarts(g1_model: mujoco.MjModel) -> None:
    controller = G1Locomotion(g1_model, 1, torch.device("cpu"))
    walking = torch.tensor([[0.5, 0.0, 0.0]])
    controller._advance_phase(walking)
    torch.testing.assert_close(controller.phase[0], torch.tensor([PHASE_STEP, PHASE_STEP - math.pi]))
    controller._advance_phase(torch.zeros(1, 3))
    torch.testing.assert_close(controller.phase[0], torch.tensor([math.pi, math.pi]))
    controller._advance_phase(walking)
    torch.testing.assert_close(controller.phase[0], torch.tensor([0.0, math.pi]))


@pytest.mark.parametrize("backend", BACKENDS)
def test_walks_ten_seconds_without_falling_and_arms_follow_commands(g1_model: mujoco.MjModel, backend: str) -> None:
    sim = make_simulator(g1_model, backend, 2)
    controller = G1Locomotion(g1_model, 2, sim.device)
    velocity = torch.tensor([[0.5, 0.0, 0.0], [0.5, 0.0, 0.0]], device=sim.device)
    arms = controller.default_arms(2).clone()
    arms[1, 0] = -1.0  # world 1 raises its left shoulder forward
    arms[1, 3] = 1.2  # and bends its left elbow
    lowest = math.inf
    for _ in range(500):  # 10 s at 50 Hz
        sim.ctrl[:] = controller(sim.qpos, sim.qvel, velocity, arms).to(sim.dtype)
        sim.step(PHYSICS_SUBSTEPS)
        lowest = min(lowest, float(sim.qpos[:, 2].min()))
    forward = sim.qpos[:, 0].double().cpu()
    print(f"{backend}: walked {forward.tolist()} m in 10 s, lowest pelvis {lowest:.2f} m")
    assert lowest > 0.6, "G1 fell"
    assert bool((forward > 2.5).all()), "0.5 m/s for 10 s should cover well over 2.5 m"
    arm_joints = sim.qpos[1, 7 + 15 : 7 + 29].double().cpu()
    assert abs(float(arm_joints[0]) + 1.0) < 0.15 and abs(float(arm_joints[3]) - 1.2) < 0.15
