"""Both backends behind one interface: state round-trips, tiling, determinism, overflow,
and agreement with each other on the Spot + box scene.

The warp cases run mujoco_warp on warp's CPU device; its first kernel compile for a
scene takes about half a minute (cached afterwards under ~/.cache/warp), hence `slow`.
"""

from __future__ import annotations

import math

import mujoco
import pytest
import torch

from tasks.robots import spot
from tasks.robots.spot_locomotion import SpotLocomotion
from tasks.scenes import build_scene, home_controls
from tasks.sim import BufferOverflow, BufferSizes, Simulator, make_simulator

BACKENDS = ["mujoco", pytest.param("warp", marks=pytest.mark.slow)]
NWORLD = 4
SUBSTEPS = 2


@pytest.fixture(scope="module")
def spot_box() -> mujoco.MjModel:
    return build_scene("spot_box")


@pytest.fixture(scope="module", params=BACKENDS)
def sim(request: pytest.FixtureRequest, spot_box: mujoco.MjModel) -> Simulator:
    return make_simulator(spot_box, request.param, NWORLD)


def _hold_home(sim: Simulator) -> None:
    sim.ctrl[:] = torch.as_tensor(home_controls(sim.model), dtype=sim.dtype, device=sim.device)


def _arm_wave(sim: Simulator, t: float) -> None:
    """Home targets plus a shoulder and elbow motion, different in every world."""
    _hold_home(sim)
    phase = torch.arange(sim.nworld, device=sim.device, dtype=sim.dtype)
    sim.ctrl[:, 12] += 0.6 * torch.sin(2 * math.pi * t + phase)
    sim.ctrl[:, 14] += 0.4 * torch.sin(3 * math.pi * t + phase)


def test_tensors_are_batched_on_the_backend_device(sim: Simulator) -> None:
    model = sim.model
    assert sim.qpos.shape == (NWORLD, model.nq)
    assert sim.qvel.shape == (NWORLD, model.nv)
    assert sim.ctrl.shape == (NWORLD, model.nu)
    assert sim.sensordata.shape == (NWORLD, model.nsensordata)
    for tensor in (sim.qpos, sim.qvel, sim.ctrl, sim.sensordata):
        assert tensor.device == sim.device


def test_reset_puts_every_world_at_the_home_keyframe(sim: Simulator) -> None:
    sim.reset()
    home = torch.as_tensor(sim.model.key("home").qpos, dtype=sim.dtype, device=sim.device)
    torch.testing.assert_close(sim.qpos, home.expand(NWORLD, -1))
    base = sim.model.sensor("base_pos").adr[0]
    assert float(sim.sensordata[0, base + 2]) > 0.5  # sensors were computed at the new state


def test_qpos_view_is_live_in_both_directions(sim: Simulator) -> None:
    sim.reset()
    sim.qpos[1, 0] = 0.25
    assert float(sim.get_state([1])[0, sim.layout.slices["qpos"]][0]) == pytest.approx(0.25)
    row = sim.get_state([2])
    row[0, sim.layout.slices["qpos"].start] = -0.5
    sim.set_state(row, [2])
    assert float(sim.qpos[2, 0]) == pytest.approx(-0.5)


def test_get_set_state_round_trip_restores_the_trajectory(sim: Simulator) -> None:
    sim.reset()
    _hold_home(sim)
    sim.step(SUBSTEPS)
    saved = sim.get_state()
    for call in range(10):
        _arm_wave(sim, call * 0.02)
        sim.step(SUBSTEPS)
    first = sim.qpos.clone()
    sim.set_state(saved)
    for call in range(10):
        _arm_wave(sim, call * 0.02)
        sim.step(SUBSTEPS)
    torch.testing.assert_close(sim.qpos, first, rtol=0, atol=0)  # bit-identical replay


def test_broadcast_makes_destination_worlds_continue_exactly_like_the_source(sim: Simulator) -> None:
    sim.reset()
    for call in range(5):
        _arm_wave(sim, call * 0.02)
        sim.step(SUBSTEPS)
    sim.broadcast(0, [1, 2, 3])
    torch.testing.assert_close(sim.get_state([1, 2, 3]), sim.get_state([0]).expand(3, -1), rtol=0, atol=0)
    _hold_home(sim)
    sim.step(SUBSTEPS * 5)
    for world in (1, 2, 3):
        torch.testing.assert_close(sim.qpos[world], sim.qpos[0], rtol=0, atol=0)


def test_broadcast_rejects_mismatched_world_lists(sim: Simulator) -> None:
    with pytest.raises(ValueError, match="broadcast needs 1 or 3 source worlds, got 2"):
        sim.broadcast([0, 1], [1, 2, 3])
    with pytest.raises(IndexError, match=r"\[0, 3\]"):
        sim.broadcast(0, [7])


def test_same_start_and_controls_give_the_same_trajectory(spot_box: mujoco.MjModel) -> None:
    runs = []
    for _ in range(2):
        sim = make_simulator(spot_box, "mujoco", 2, nthread=2)
        for call in range(25):
            _arm_wave(sim, call * 0.02)
            sim.step(SUBSTEPS)
        runs.append(sim.get_state())
    torch.testing.assert_close(runs[0], runs[1], rtol=0, atol=0)


def test_thread_count_does_not_change_results(spot_box: mujoco.MjModel) -> None:
    states = []
    for nthread in (1, 2):
        sim = make_simulator(spot_box, "mujoco", NWORLD, nthread=nthread)
        for call in range(10):
            _arm_wave(sim, call * 0.02)
            sim.step(SUBSTEPS)
        states.append(sim.get_state())
    torch.testing.assert_close(states[0], states[1], rtol=0, atol=0)


def _walking_controls(model: mujoco.MjModel, calls: int) -> list[torch.Tensor]:
    """A physically sensible open-loop control sequence: what Spot's locomotion policy
    commands, on the CPU backend, while walking at 0.3 m/s and swinging its arm."""
    sim = make_simulator(model, "mujoco", NWORLD)
    controller = SpotLocomotion(model, NWORLD, sim.device)
    sequence = []
    for call in range(calls):
        arm = torch.tensor(spot.ARM_READY, dtype=torch.float32).expand(NWORLD, -1).clone()
        phase = torch.arange(NWORLD) + 2 * math.pi * call * 0.02
        arm[:, 0] += 0.6 * torch.sin(phase)
        arm[:, 2] += 0.4 * torch.sin(1.5 * phase)
        command = controller.command(torch.tensor([[0.3, 0.0, 0.0]] * NWORLD), arm)
        controls = controller(sim.qpos, sim.qvel, command).double()
        sequence.append(controls)
        sim.ctrl[:] = controls
        sim.step(SUBSTEPS)
    return sequence


@pytest.mark.slow
def test_backends_agree_on_spot_box_over_one_second(spot_box: mujoco.MjModel) -> None:
    """Same start, same open-loop control sequence: qpos within 1e-3 (m or rad) after 1 s.

    Seen: 1.4e-5. Warp runs in float32 and its contact solver is not bit-identical, so
    the bound leaves room for single-precision drift, not for different physics.
    """
    controls = _walking_controls(spot_box, calls=50)  # 50 calls x 2 substeps x 0.01 s = 1 s
    cpu = make_simulator(spot_box, "mujoco", NWORLD)
    gpu = make_simulator(spot_box, "warp", NWORLD)
    worst = 0.0
    for control in controls:
        for sim in (cpu, gpu):
            sim.ctrl[:] = control.to(device=sim.device, dtype=sim.dtype)
            sim.step(SUBSTEPS)
        worst = max(worst, float((cpu.qpos - gpu.qpos.to(cpu.dtype).cpu()).abs().max()))
    assert float(cpu.time[0]) == pytest.approx(1.0)
    print(f"largest qpos difference over 1 s: {worst:.2e}")
    assert worst < 1e-3, f"backends drifted apart by {worst}"
    assert float(cpu.qpos[:, 0].min()) > 0.15, "Spot must have walked, so the test covers gait contacts"


def _crowded_floor(memory: str) -> mujoco.MjModel:
    """Six boxes resting on the floor: 24 contacts, in an arena of `memory` bytes."""
    boxes = "".join(
        f'<body pos="{0.3 * i} 0 0.1"><freejoint/><geom type="box" size=".1 .1 .1"/></body>' for i in range(6)
    )
    home = " ".join(f"{0.3 * i} 0 0.099 1 0 0 0" for i in range(6))
    return mujoco.MjModel.from_xml_string(
        f'<mujoco><size memory="{memory}"/><worldbody><geom type="plane" size="5 5 .1"/>{boxes}</worldbody>'
        f'<keyframe><key name="home" qpos="{home}"/></keyframe></mujoco>'
    )


@pytest.mark.parametrize("backend", BACKENDS)
def test_buffer_overflow_is_detected_and_reported(backend: str) -> None:
    # The CPU engine grows contacts into its arena (too small here); warp's buffers are fixed.
    model = _crowded_floor("12K" if backend == "mujoco" else "1M")
    sizes = BufferSizes(nconmax=2, njmax=8) if backend == "warp" else None
    sim = make_simulator(model, backend, 2, sizes=sizes)
    sim.step(3)
    assert bool(sim.overflow().all())
    with pytest.raises(BufferOverflow, match="overflowed in 2 of 2 worlds"):
        sim.check_overflow()
    sim.clear_overflow()
    assert not bool(sim.overflow().any())


def test_buffers_are_sized_from_the_scene(spot_box: mujoco.MjModel) -> None:
    from tasks.sim import buffer_sizes

    sizes = buffer_sizes(spot_box)
    data = mujoco.MjData(spot_box)
    mujoco.mj_resetDataKeyframe(spot_box, data, 0)
    mujoco.mj_forward(spot_box, data)
    assert sizes.nconmax >= 3 * data.ncon
    assert sizes.njmax >= sizes.nconmax


def test_bad_settings_are_rejected_with_the_field_name(spot_box: mujoco.MjModel) -> None:
    with pytest.raises(ValueError, match="nworld=0 must be >= 1"):
        make_simulator(spot_box, "mujoco", 0)
    with pytest.raises(ValueError, match="backend='jax' must be one of mujoco, warp"):
        make_simulator(spot_box, "jax", 1)  # type: ignore[arg-type]
    sim = make_simulator(spot_box, "mujoco", 1)
    with pytest.raises(ValueError, match="nsubsteps=0 must be >= 1"):
        sim.step(0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_per_world_object_mass_changes_only_that_world(spot_box: mujoco.MjModel, backend: str) -> None:
    """The same 30 N push slides the 1.2 kg box (friction ~8 N) but not a 12 kg one (~82 N)."""
    sim = make_simulator(spot_box, backend, 2)
    box = spot_box.body("box").id
    mass = sim.model_fields["body_mass"]
    inertia = sim.model_fields["body_inertia"]
    assert mass.shape == (2, spot_box.nbody) and inertia.shape == (2, spot_box.nbody, 3)
    mass[1, box] *= 10.0
    inertia[1, box] *= 10.0
    sim.refresh_constants()
    sim.reset()
    state = sim.get_state()
    force = sim.layout.slices["xfrc_applied"].start + 6 * box
    state[:, force] = 30.0  # along +x, in both worlds
    sim.set_state(state)
    sim.step(50)  # 0.5 s
    box_x = spot_box.joint("box_joint").qposadr[0]
    travelled = (sim.qpos[:, box_x] - 1.5).double().cpu()
    print(f"{backend}: light box slid {float(travelled[0]):.3f} m, heavy box {float(travelled[1]):.3f} m")
    assert float(travelled[0]) > 0.2
    assert abs(float(travelled[1])) < 0.01
    assert float(sim.model_fields["body_mass"][0, box]) == pytest.approx(1.2)
