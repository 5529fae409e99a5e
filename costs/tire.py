"""Dense costs of the two tire tasks: uprightness of the ring, the gripper to where it
should act on the tire, the base to a stand-off point; for rolling, the tire to the
goal too."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch
from pydantic import Field

from costs.base import CostModel
from costs.common import base_speed, behind, heading_error, push_direction, tilt
from costs.norms import l2, smooth_abs
from tasks.geometry import z_axis_up
from tasks.objects import TIRE_RADIUS, TIRE_WIDTH
from tasks.observations import to_heading

if TYPE_CHECKING:
    from tasks.env import Env

STANDOFF_M = 0.9
UPRIGHT_STANDOFF_M = 0.75
UPRIGHT_FOOT_TURN = math.pi / 4


def tilt_to_go(quat: torch.Tensor) -> torch.Tensor:
    """1 - the ring's tilt / 90 deg: 1 flat, 0 upright. Linear in the angle, so the first
    degree of a lift already pays; `exp|z|` (flatness) is flat to second order there, and
    a planner that never lifts far sees no difference between its samples."""
    return 1.0 - torch.acos(z_axis_up(quat).abs().clamp(max=1.0)) / (math.pi / 2)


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


class SpotTireRollCost(CostModel):
    task = "spot_tire_roll"
    tire_to_goal: float = Field(default=10.0, ge=0, le=30, description="tire centre to goal, planar (m)")
    flatness: float = Field(default=10.0, ge=0, le=30, description="|world z of the ring axis|: 0 when upright")
    gripper_to_push_point: float = Field(default=4.0, ge=0, le=20, description="gripper to the tread behind the tire")
    base_to_approach: float = Field(default=1.0, ge=0, le=10, description="base to the stand-off point behind the tire")
    heading: float = Field(default=0.5, ge=0, le=10, description="1 - cos(heading error to the tire)")
    speed: float = Field(default=0.05, ge=0, le=2, description="squared commanded base velocity")
    upright: float = Field(default=5.0, ge=0, le=50, description="torso tilt, 1 - cos")

    def terms(self, env: Env) -> torch.Tensor:
        tire = env.sensor("tire_pos")
        direction = push_direction(tire, env.goal)
        push_point = behind(tire, direction, TIRE_RADIUS * 0.7, tire[:, 2] + 0.15)
        approach = behind(tire, direction, STANDOFF_M, 0.0)
        base = env.sensor("base_pos")
        return torch.stack(
            [
                smooth_abs(tire[:, :2] - env.goal[:, :2]),
                z_axis_up(env.sensor("tire_quat")).abs(),
                l2(env.sensor("gripper_pos") - push_point),
                smooth_abs(base[:, :2] - approach[:, :2]),
                heading_error(env, tire),
                base_speed(env),
                tilt(env),
            ],
            dim=1,
        )
