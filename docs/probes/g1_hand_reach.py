"""How low can G1's palms reach while the torso stays upright, as our G1 controller keeps it?

The holosoma locomotion policy has no torso height or pitch input, so the only way to get
a hand to an object is the arm. This samples the 7 left-arm joints of the standing home
pose uniformly (within the planner's command limits, then within the joint ranges) and
reports the lowest palm height, next to the top of the paper's 0.5 m box.

    python docs/probes/g1_hand_reach.py
"""

from __future__ import annotations

import mujoco
import numpy as np

from tasks.objects import BOX_SIZE
from tasks.robots import g1
from tasks.robots.g1_robot import G1Robot

SAMPLES = 50_000


def lowest_palm(model: mujoco.MjModel, home: np.ndarray, addresses: np.ndarray, lower, upper) -> float:
    """The lowest left palm over SAMPLES poses of the joints at qpos `addresses`, drawn
    uniformly in [lower, upper]."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    lowest = np.inf
    for _ in range(SAMPLES):
        data.qpos[:] = home
        data.qpos[addresses] = rng.uniform(lower, upper)
        mujoco.mj_kinematics(model, data)
        lowest = min(lowest, float(data.site(g1.HAND_SITES[0]).xpos[2]))
    return lowest


def main() -> None:
    robot = G1Robot()
    model = robot.spec().compile()
    home, _ = robot.home(model)
    left_arm = slice(0, 7)  # of the 14 arm actuators, left first
    joints = [model.actuator(i).trnid[0] for i in range(g1.ARMS.start, g1.ARMS.stop)][left_arm]
    addresses = model.jnt_qposadr[joints]
    command = np.array(robot.limits.arm_lower)[left_arm], np.array(robot.limits.arm_upper)[left_arm]
    ranges = model.jnt_range[joints]
    print(f"box top: {BOX_SIZE:.2f} m")
    print(f"lowest palm, planner's arm limits: {lowest_palm(model, home, addresses, *command):.3f} m")
    print(f"lowest palm, full joint ranges: {lowest_palm(model, home, addresses, ranges[:, 0], ranges[:, 1]):.3f} m")


if __name__ == "__main__":
    main()
