"""Where one physics step of a task's scene goes, by MuJoCo's own stage timers.

`bench plan` says how much of a replan is physics; this says which part of a step that
physics is (collision, constraint solve, integration), per integrator, so a change to
the sample worlds' physics (`--rollout-integrator`, `--rollout-substeps`) can be judged
before it is benchmarked. The robot stands under its home targets for a second first, so
its feet are in contact.

    python docs/probes/step_timers.py [TASK] [--steps N]
"""

from __future__ import annotations

import argparse
import time

import mujoco

from tasks.registry import TASKS, make_task
from workbench.planning.sim_spec import INTEGRATORS

STAGES = ("mjTIMER_POSITION", "mjTIMER_VELOCITY", "mjTIMER_CONSTRAINT", "mjTIMER_ADVANCE")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", nargs="?", default="spot_box_push", choices=sorted(TASKS))
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per integrator")
    args = parser.parse_args()
    model = make_task(args.task).build_model()
    settled = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, settled, model.key("home").id)
    while settled.time < 1.0:
        mujoco.mj_step(model, settled)
    print(f"{args.task}: nv {model.nv}, {settled.ncon} contacts; microseconds per step")
    print(f"{'integrator':<13} {'step':>7} " + " ".join(f"{s.removeprefix('mjTIMER_').lower():>10}" for s in STAGES))
    for name, integrator in INTEGRATORS.items():
        model.opt.integrator = integrator
        data = mujoco.MjData(model)
        data.qpos[:], data.qvel[:], data.ctrl[:] = settled.qpos, settled.qvel, settled.ctrl
        mujoco.mj_forward(model, data)
        for timer in data.timer:
            timer.duration, timer.number = 0.0, 0
        started = time.perf_counter()
        for _ in range(args.steps):
            mujoco.mj_step(model, data)
        step_us = (time.perf_counter() - started) / args.steps * 1e6
        stages = [data.timer[getattr(mujoco.mjtTimer, s)] for s in STAGES]
        cells = " ".join(f"{t.duration / max(t.number, 1) * 1e6:>10.1f}" for t in stages)
        print(f"{name:<13} {step_us:>7.1f} {cells}")


if __name__ == "__main__":
    main()
