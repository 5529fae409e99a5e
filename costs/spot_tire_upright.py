"""Dense cost of spot_tire_upright: uprightness of the ring, the gripper just inside the
near rim, a front foot at the rim beside it, the base at a stand-off."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch
from pydantic import Field

from costs.base import CostModel
from costs.common import base_speed, behind, heading_error, push_direction, tilt
from costs.norms import l2
from costs.tire import tilt_to_go
from tasks.geometry import z_axis_up
from tasks.objects import TIRE_RADIUS, TIRE_WIDTH
from tasks.observations import to_heading

if TYPE_CHECKING:
    from tasks.env import Env

UPRIGHT_STANDOFF_M = 0.75
UPRIGHT_FOOT_TURN = math.pi / 4


class SpotTireUprightCost(CostModel):
    """Shaped after judo's SpotTireUpright (read for its structure, not its code): an
    orientation term much heavier than the rest, the gripper just inside the near rim,
    a front foot at the rim beside it to stop the ring sliding, the base at a stand-off,
    and penalties for the gripper deep in the hole or low away from the tire. The first
    version (flatness linear, gripper above the rim, no foot) never tilted the tire in
    50 GPU episodes: a flat ring gives no signal until something lifts it. The exp-shaped
    flatness is flat to second order there too, so the `tilt` term, linear in the angle,
    is what pays for a first degree of lift (at K=256 on the CPU, 11 of 16 episodes stood
    up with it; without it, 1 of the same 16 by 13.6 s, when 10 had with it;
    docs/BENCHMARKS.md)."""

    task = "spot_tire_upright"
    mode_terms = ("gripper_to_rim", "foot_to_rim", "gripper_too_deep", "gripper_low")
    flatness: float = Field(
        default=20.0, ge=0, le=300, description="exp|world z of the ring axis| - 1: 1.72 flat, 0 upright"
    )
    tilt: float = Field(
        default=40.0, ge=0, le=300, description="1 - ring tilt / 90 deg: linear in the angle, so a first lift pays"
    )
    gripper_to_rim: float = Field(
        default=1.0, ge=0, le=50, description="gripper to 5 cm inside the near rim, 10 cm above the flat tire's middle"
    )
    foot_to_rim: float = Field(
        default=0.5, ge=0, le=50, description="nearer front foot to the rim 45 deg off the robot"
    )
    base_to_standoff: float = Field(default=0.5, ge=0, le=10, description="base distance to the tire off 0.75 m")
    gripper_too_deep: float = Field(
        default=15.0, ge=0, le=100, description="gripper within half a radius of the centre"
    )
    gripper_low: float = Field(
        default=10.0, ge=0, le=100, description="gripper low (under the flat top + 5 cm), off the tire"
    )
    heading: float = Field(default=0.5, ge=0, le=10, description="1 - cos(heading error to the tire)")
    speed: float = Field(default=0.05, ge=0, le=2, description="squared commanded base velocity")
    upright: float = Field(default=5.0, ge=0, le=50, description="torso tilt, 1 - cos")

    def terms(self, env: Env) -> torch.Tensor:
        tire = env.sensor("tire_pos")
        base = env.sensor("base_pos")
        gripper = env.sensor("gripper_pos")
        towards_robot = push_direction(tire, base)
        rim = behind(tire, -towards_robot, TIRE_RADIUS - 0.05, TIRE_WIDTH / 2 + 0.1)
        feet = []
        for foot, turn in (("foot_0", -UPRIGHT_FOOT_TURN), ("foot_1", UPRIGHT_FOOT_TURN)):  # front left, right
            side = to_heading(towards_robot, towards_robot.new_full((len(tire),), -turn))  # turned by `turn`
            feet.append(l2(env.sensor(f"{foot}_pos") - behind(tire, -side, TIRE_RADIUS, 0.1)))
        from_centre = (gripper - tire).norm(dim=1)
        low = gripper[:, 2] < TIRE_WIDTH + 0.05
        quat = env.sensor("tire_quat")
        return torch.stack(
            [
                torch.exp(z_axis_up(quat).abs()) - 1.0,
                tilt_to_go(quat),
                l2(gripper - rim),
                torch.minimum(feet[0], feet[1]),
                ((base[:, :2] - tire[:, :2]).norm(dim=1) - UPRIGHT_STANDOFF_M).abs(),
                (from_centre < TIRE_RADIUS / 2).float(),
                (low & (from_centre > TIRE_RADIUS)).float(),
                heading_error(env, tire),
                base_speed(env),
                tilt(env),
            ],
            dim=1,
        )


COST_MODEL = SpotTireUprightCost
