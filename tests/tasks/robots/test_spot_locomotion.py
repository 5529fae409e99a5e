"""Spot's frozen locomotion controller: the network matches the pack's ONNX file, the
observation is built as judo builds it, and the controller walks and turns Spot on
both backends."""

from __future__ import annotations

import mujoco
import numpy as np
import onnxruntime
import pytest
import torch

from tasks.assets import asset_path
from tasks.geometry import yaw
from tasks.robots import spot
from tasks.robots.spot_locomotion import ONNX, PHYSICS_SUBSTEPS, SpotLocomotion, locomotion_network
from tasks.scenes import build_scene
from tasks.sim import Simulator, make_simulator

BACKENDS = ["mujoco", pytest.param("warp", marks=pytest.mark.slow)]


@pytest.fixture(scope="module")
def spot_model() -> mujoco.MjModel:
    return build_scene("spot")


def test_network_matches_onnxruntime_on_the_pack_policy() -> None:
    session = onnxruntime.InferenceSession(str(asset_path(spot.PACK, ONNX)))
    network = locomotion_network()
    observations = np.random.default_rng(0).normal(size=(64, 84)).astype(np.float32)
    expected = np.concatenate([session.run(None, {"obs": row[None]})[0] for row in observations])
    actual = network(torch.from_numpy(observations)).numpy()
    assert np.abs(actual - expected).max() < 1e-4


def test_observation_of_a_standing_robot(spot_model: mujoco.MjModel) -> None:
    sim = make_simulator(spot_model, "mujoco", 2)
    controller = SpotLocomotion(spot_model, 2, sim.device)
    command = controller.command(torch.tensor([[0.5, 0.0, 0.1]] * 2), torch.tensor(spot.ARM_READY).expand(2, -1))
    observation = controller.observation(sim.qpos, sim.qvel, command)
    assert observation.shape == (2, 84)
    torch.testing.assert_close(observation[:, 6:9], torch.tensor([[0.0, 0.0, -1.0]] * 2))  # gravity
    torch.testing.assert_close(observation[:, 9:34], command)
    # Joint offsets in the policy's order: arm_sh0 first, then the four hip-x joints.
    home = torch.as_tensor(spot.home_joint_positions(), dtype=torch.float32)
    default = torch.tensor([0.12, 0.5, -1.0] * 2 + [0.12, 0.5, -1.0] * 2 + [0.0, -0.9, 1.8, 0.0, -0.9, 0.0, -1.54])
    offsets = observation[0, 34:53]
    assert float(offsets[0]) == pytest.approx(float(home[12] - default[12]))  # arm_sh0
    assert float(offsets[1]) == pytest.approx(float(home[0] - default[0]))  # fl_hx
    assert float(offsets[18]) == pytest.approx(float(home[18] - default[18]))  # gripper
    torch.testing.assert_close(observation[:, 72:84], torch.zeros(2, 12))  # no previous action yet


def test_targets_map_leg_outputs_back_to_mujoco_order(spot_model: mujoco.MjModel) -> None:
    controller = SpotLocomotion(spot_model, 1, torch.device("cpu"))
    command = controller.command(torch.zeros(1, 3), torch.tensor(spot.ARM_READY)[None].float())
    action = torch.zeros(1, 12)
    action[0, 1] = 1.0  # the policy's second output is fr_hx
    targets = controller.targets(action, command)
    assert float(targets[0, 3]) == pytest.approx(-0.12 + 0.2)  # fr_hx in MuJoCo order
    torch.testing.assert_close(targets[0, 12:], torch.tensor(spot.ARM_READY).float())


def _drive(sim: Simulator, controller: SpotLocomotion, velocity: list[list[float]], seconds: float) -> None:
    arm = torch.tensor(spot.ARM_READY, dtype=torch.float32, device=sim.device).expand(sim.nworld, -1)
    command = controller.command(torch.tensor(velocity, device=sim.device), arm)
    for _ in range(round(seconds * 50)):
        sim.ctrl[:] = controller(sim.qpos, sim.qvel, command).to(sim.dtype)
        sim.step(PHYSICS_SUBSTEPS)


@pytest.mark.parametrize("backend", BACKENDS)
def test_walks_forward_and_turns_on_command(spot_model: mujoco.MjModel, backend: str) -> None:
    sim = make_simulator(spot_model, backend, 2)
    controller = SpotLocomotion(spot_model, 2, sim.device)
    _drive(sim, controller, [[0.5, 0.0, 0.0], [0.0, 0.0, 0.5]], seconds=5.0)
    position = sim.qpos[:, :3].double().cpu()
    heading = yaw(sim.qpos[:, 3:7].float()).cpu()
    print(f"{backend}: forward {position[0, 0]:.2f} m, turned {heading[1]:.2f} rad in 5 s")
    assert 2.0 <= float(position[0, 0]) <= 2.8
    assert abs(float(position[0, 1])) < 0.3
    assert float(heading[1]) > 1.5  # 0.5 rad/s for 5 s
    assert bool((position[:, 2] > 0.4).all()), "the base must stay up"
    up = torch.tensor([0.0, 0.0, -1.0])
    gravity_body = controller.observation(sim.qpos, sim.qvel, torch.zeros(2, 25, device=sim.device))[:, 6:9]
    assert bool((gravity_body.cpu() @ up > 0.95).all()), "the base must stay level"
