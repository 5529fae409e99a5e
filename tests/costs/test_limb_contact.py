"""The limb-contact term counts leg and body contact with the object, and only that."""

from __future__ import annotations

import torch

from costs.common import limb_contact
from costs.registry import cost_model
from tasks.env import Env
from tasks.registry import make_task


def test_limb_contact_counts_legs_and_body_touching_the_box_not_the_arm() -> None:
    env = Env(make_task("spot_box_push"), "mujoco", nworld=2)
    env.reset()
    env.sim.step(1)
    assert limb_contact(env).tolist() == [0.0, 0.0]  # the box starts out of reach
    box = env.model.joint("box_joint").qposadr[0]
    base = env.sim.qpos[0, 0:2]
    env.sim.qpos[0, box : box + 2] = base + torch.tensor([0.45, 0.0], dtype=torch.float64)  # against the front legs
    env.sim.step(1)  # contacts (and the contact sensors) are computed inside the step
    touching = dict(zip(env.task.robot.part_groups, env.task.touching(env)[0].tolist(), strict=True))
    assert touching["legs"] and not touching["arm"]
    assert limb_contact(env).tolist() == [float(touching["legs"]) + float(touching["body"]), 0.0]


def test_limb_contact_is_a_box_push_weight_that_defaults_to_off() -> None:
    for task in ("spot_box_push", "g1_box_push"):
        model = cost_model(task)
        assert model.limb_contact == 0.0
        assert model.term_names()[-1] == "limb_contact"
