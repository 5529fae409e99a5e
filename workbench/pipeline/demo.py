"""`smpc2rl demo`: a headless run of one Spot scene, printing what the simulator did.

It checks, without a browser, that the asset packs, the scene build, a backend and
Spot's frozen locomotion policy work on a machine. Spot is commanded to walk straight
ahead at `speed` with its arm held ready; in the box scene it walks into the box and
shoves it.
"""

from __future__ import annotations

import time

import torch

from tasks.robots import spot
from tasks.robots.base import CONTROL_RATE_HZ
from tasks.robots.spot_locomotion import PHYSICS_SUBSTEPS, SpotLocomotion
from tasks.scenes import build_scene
from tasks.sim import Backend, Simulator, make_simulator


def run_demo(scene: str, backend: Backend, seconds: float, speed: float = 0.5) -> None:
    model = build_scene(scene)
    sim = make_simulator(model, backend, nworld=1)
    controller = SpotLocomotion(model, 1, sim.device)
    print(
        f"scene {scene}: nq={model.nq} nv={model.nv} nu={model.nu} timestep={model.opt.timestep} s, "
        f"backend {backend} on {sim.device}; commanding vx={speed} m/s"
    )
    arm = torch.tensor(spot.ARM_READY, dtype=torch.float32, device=sim.device)[None]
    command = controller.command(torch.tensor([[speed, 0.0, 0.0]], device=sim.device), arm)
    sensors = {model.sensor(i).name for i in range(model.nsensor)}
    objects = [name for name in ("box", "tire") if f"{name}_pos" in sensors]
    steps = round(seconds * CONTROL_RATE_HZ)
    start = time.perf_counter()
    for step in range(steps + 1):
        if step % CONTROL_RATE_HZ == 0:
            print(f"t={float(sim.time[0]):5.2f} s  " + "  ".join(_where(sim, name) for name in ["base", *objects]))
        if step < steps:
            sim.ctrl[:] = controller(sim.qpos, sim.qvel, command).to(sim.dtype)
            sim.step(PHYSICS_SUBSTEPS)
    sim.synchronize()
    wall = time.perf_counter() - start
    sim.check_overflow()
    simulated = float(sim.time[0])
    speedup = simulated / wall
    print(f"simulated {simulated:.2f} s in {wall:.2f} s wall ({speedup:.1f}x real time), no overflow")


def _where(sim: Simulator, name: str) -> str:
    address = sim.model.sensor(f"{name}_pos").adr[0]
    x, y, z = sim.sensordata[0, address : address + 3].tolist()
    return f"{name} ({x:+.2f}, {y:+.2f}, {z:.2f}) m"
