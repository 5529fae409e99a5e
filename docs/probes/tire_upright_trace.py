"""Where does a spot_tire_upright episode stall? One closed-loop episode, traced.

The GPU table has the default preset at 22% (target 70%) and says little about the
failures. This prints, every second of plant time, the ring's tilt and height, the
gripper relative to the ring (radial distance from its axis, height above the floor),
the base's distance to the ring, and the elite's discounted cost per term (weighted),
so a cost change can be judged by what the robot does with it, not only by the rate.

    python docs/probes/tire_upright_trace.py [PRESET] [--samples K] [--seconds S] [--seed N]
"""

from __future__ import annotations

import argparse

import torch

from costs.registry import cost_model
from costs.tire import tilt_to_go
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from workbench.planning.loop import PlanningLoop
from workbench.presets import load_preset

REPORT_EVERY_S = 1.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("preset", nargs="?", default="presets/spot_tire_upright_default.json")
    parser.add_argument("--samples", type=int, default=64, help="K (the GPU tables use 256)")
    parser.add_argument("--seconds", type=float, default=20.0, help="plant time to trace")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    preset = load_preset(args.preset)
    config = preset.planner.model_copy(update={"samples_per_tile": args.samples})
    cost = cost_model(preset.task, preset.weights)
    loop = PlanningLoop(make_task(preset.task, preset.task_config), cost, config, seed=args.seed)
    plant, names = loop.plant, cost.term_names()
    weights = loop.smpc.weights
    print("t_s tilt_deg tire_z_m grip_radial_m grip_z_m base_dist_m | elite cost per term: " + " ".join(names))
    steps_per_report = round(REPORT_EVERY_S / CONTROL_DT)
    while plant.steps[0] * CONTROL_DT < args.seconds:
        plan = loop.smpc.plan(plant.get_state())
        elite_terms = plan.term_costs[0, plan.elite[0]] * weights
        for step in range(config.execution_steps):
            result = loop.plant_step(plan.actions[:, step])
            if bool(result.terminated[0] | result.truncated[0]):
                print(f"episode ended at {plant.steps[0] * CONTROL_DT:.2f} s: success={bool(result.success[0])}")
                return
            if int(plant.steps[0]) % steps_per_report == 0:
                tire, gripper = plant.sensor("tire_pos")[0], plant.sensor("gripper_pos")[0]
                tilt = 90.0 * (1.0 - float(tilt_to_go(plant.sensor("tire_quat"))[0]))
                radial = float((gripper[:2] - tire[:2]).norm())
                base_dist = float((plant.sensor("base_pos")[0, :2] - tire[:2]).norm())
                terms = " ".join(f"{float(v):.1f}" for v in elite_terms)
                print(
                    f"{plant.steps[0] * CONTROL_DT:5.1f} {tilt:5.1f} {float(tire[2]):.3f} {radial:.3f} "
                    f"{float(gripper[2]):.3f} {base_dist:.3f} | {terms}",
                    flush=True,
                )


if __name__ == "__main__":
    with torch.no_grad():
        main()
