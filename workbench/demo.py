"""`smpc2rl demo`: a headless run of one Spot scene, printing what the simulator did.

This is the README's first command until the web workbench lands: it proves the
assets, the scene build and a backend work on a fresh clone. The robot holds its
stance with its joint position actuators (no locomotion policy yet), so it settles
under its own weight; the printout says how far.
"""

from __future__ import annotations

import time

import torch

from tasks.scenes import build_scene, home_controls
from tasks.sim import Backend, make_simulator

CONTROL_SUBSTEPS = 2  # 50 Hz control over a 0.01 s physics step


def run_demo(scene: str, backend: Backend, seconds: float) -> None:
    model = build_scene(scene)
    sim = make_simulator(model, backend, nworld=1)
    print(
        f"scene {scene}: nq={model.nq} nv={model.nv} nu={model.nu} timestep={model.opt.timestep} s, "
        f"backend {backend} on {sim.device}"
    )
    sim.ctrl[:] = torch.as_tensor(home_controls(model), dtype=sim.dtype, device=sim.device)
    base = model.sensor("base_pos").adr[0]
    calls = round(seconds / (CONTROL_SUBSTEPS * model.opt.timestep))
    start = time.perf_counter()
    for call in range(calls + 1):
        if call % 50 == 0:
            position = sim.sensordata[0, base : base + 3].tolist()
            print(
                f"t={float(sim.time[0]):5.2f} s  base site at x={position[0]:+.3f} y={position[1]:+.3f} "
                f"z={position[2]:.3f} m"
            )
        if call < calls:
            sim.step(CONTROL_SUBSTEPS)
    sim.synchronize()
    wall = time.perf_counter() - start
    sim.check_overflow()
    simulated = float(sim.time[0])
    speed = simulated / wall
    print(f"simulated {simulated:.2f} s in {wall:.2f} s wall ({speed:.1f}x real time), no overflow")
