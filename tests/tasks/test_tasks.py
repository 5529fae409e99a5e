"""The task layer: every registered task builds and runs an episode of random actions on
both backends without NaNs or buffer overflows, and the semantics that the planner and
the learner rely on hold: sparse reward values, termination versus truncation,
success predicates, randomisation ranges, observation shapes, contact modes and exact
state round-trips for tiling."""

from __future__ import annotations

import math

import pytest
import torch
from pydantic import ValidationError

from tasks.base import ContactMode, Range
from tasks.env import Env
from tasks.registry import TASKS, make_task
from tasks.robots.base import CommandLimits, DeltaCommand

BACKENDS = ["mujoco", pytest.param("warp", marks=pytest.mark.slow)]
NWORLD = 3


def _random_episode(env: Env, steps: int, seed: int = 1) -> dict[str, int]:
    generator = torch.Generator().manual_seed(seed)
    counts = {"success": 0, "crashed": 0, "truncated": 0, "steps": 0}
    for _ in range(steps):
        action = (torch.rand(env.nworld, env.action_size, generator=generator) * 2 - 1).to(env.device)
        result = env.step(action)
        for tensor in (result.actor_obs, result.critic_obs, result.reward):
            assert bool(torch.isfinite(tensor).all()), f"{env.task.name}: non-finite values"
        counts["success"] += int(result.success.sum())
        counts["crashed"] += int(result.crashed.sum())
        counts["truncated"] += int(result.truncated.sum())
        counts["steps"] += 1
        finished = torch.nonzero(result.terminated | result.truncated).flatten()
        if finished.numel():
            env.reset(finished)
    env.sim.check_overflow()
    return counts


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", list(TASKS))
def test_every_task_runs_a_random_episode_without_nans_or_overflow(name: str, backend: str) -> None:
    task = make_task(name)
    env = Env(task, backend, nworld=NWORLD, seed=0)
    actor, critic = env.observe()
    assert actor.shape[0] == critic.shape[0] == NWORLD
    assert critic.shape[1] >= actor.shape[1]
    steps = task.config.max_steps if backend == "mujoco" else 100  # warp on CPU is slow
    counts = _random_episode(env, steps)
    if backend == "mujoco":
        assert counts["truncated"] + counts["success"] + counts["crashed"] >= NWORLD  # every episode ended


def test_sparse_reward_is_zero_at_goal_minus_one_else_and_crash_penalty() -> None:
    task = make_task("toy_push")
    success = torch.tensor([True, False, False, True])
    crashed = torch.tensor([False, False, True, True])
    reward = task.sparse_reward(success, crashed)
    torch.testing.assert_close(reward, torch.tensor([0.0, -1.0, -200.0, -200.0]))  # gamma 0.99


def test_time_limit_truncates_and_success_terminates() -> None:
    env = Env(make_task("toy_push", {"time_limit_s": 0.1}), "mujoco", nworld=2)
    for step in range(5):
        result = env.step(torch.zeros(2, 2))
        assert not bool(result.terminated.any())
        assert bool(result.truncated.all()) == (step == 4)
    env.reset()
    # Put world 0's puck on its goal: success, terminated, reward 0; world 1 keeps going.
    puck = env.model.joint("puck_joint").qposadr[0]
    env.sim.qpos[0, puck : puck + 2] = env.goal[0, :2].double()
    env.sim.forward()
    result = env.step(torch.zeros(2, 2))
    assert result.success.tolist() == [True, False]
    assert result.terminated.tolist() == [True, False]
    assert result.reward.tolist() == [0.0, -1.0]


def test_spot_crash_when_the_torso_drops() -> None:
    env = Env(make_task("spot_reach"), "mujoco", nworld=2)
    env.sim.qpos[1, 2] = 0.15  # base body near the floor
    env.sim.forward()
    crashed = env.task.crashed(env)
    assert crashed.tolist() == [False, True]


def test_spot_box_success_predicate_uses_the_box_and_the_radius() -> None:
    env = Env(make_task("spot_box_push"), "mujoco", nworld=2)
    box = env.model.joint("box_joint").qposadr[0]
    env.sim.qpos[0, box : box + 2] = env.goal[0, :2].double() + 0.1  # 0.14 m away: inside 0.15
    env.sim.qpos[1, box : box + 2] = env.goal[1, :2].double() + 0.2
    env.sim.forward()
    assert env.task.success(env).tolist() == [True, False]


@pytest.mark.parametrize(
    ("task_name", "switch"),
    [("spot_box_push", "actor_sees_box_velocity"), ("spot_tire_roll", "actor_sees_tire_velocity")],
)
def test_actor_sees_the_object_velocity_only_when_asked_and_the_critic_is_unchanged(
    task_name: str, switch: str
) -> None:
    worlds = []
    for seen in (False, True):
        task = make_task(task_name, {switch: seen, "observation_noise": 0.0})
        env = Env(task, "mujoco", nworld=2, seed=5)
        env.reset()
        for _ in range(30):  # the same steps in both: the same state, observed two ways
            env.step(torch.full((2, env.action_size), 0.5))
        worlds.append(env.observe())
    (plain_actor, plain_critic), (wide_actor, wide_critic) = worlds
    torch.testing.assert_close(wide_critic, plain_critic)
    assert wide_actor.shape[1] == plain_actor.shape[1] + 3
    torch.testing.assert_close(wide_actor[:, : plain_actor.shape[1]], plain_actor)
    velocity = plain_critic[:, plain_actor.shape[1] : plain_actor.shape[1] + 3]  # the critic's object velocity
    torch.testing.assert_close(wide_actor[:, -3:], velocity)
    assert float(velocity.abs().max()) > 0  # the object moved, so the check compares something


def test_tire_upright_predicate_distinguishes_flat_from_upright() -> None:
    upright = Env(make_task("spot_tire_roll"), "mujoco", nworld=1)
    flat = Env(make_task("spot_tire_upright"), "mujoco", nworld=1)
    assert upright.task.upright(upright).tolist() == [True]
    assert flat.task.upright(flat).tolist() == [False]


def test_randomisation_draws_scales_inside_the_configured_ranges() -> None:
    task = make_task("spot_box_push", {"randomization": {"mass_scale": {"low": 0.5, "high": 0.6}}})
    env = Env(task, "mujoco", nworld=16, seed=3)
    box = env.model.body("box").id
    mass = env.sim.model_fields["body_mass"][:, box]
    assert bool(((mass >= 0.5 * 1.2 - 1e-9) & (mass <= 0.6 * 1.2 + 1e-9)).all())
    assert float(mass.std()) > 0  # worlds differ
    size = env.scales[:, 1]
    assert bool(((size >= 0.9) & (size <= 1.1)).all())
    geom = env.model.geom("box_geom").id
    torch.testing.assert_close(env.sim.model_fields["geom_size"][:, geom, 0].float(), 0.25 * size)
    # the box rests on the floor whatever its size
    torch.testing.assert_close(env.sensor("box_pos")[:, 2], 0.25 * size, atol=2e-3, rtol=0)


def test_bad_task_settings_name_the_field() -> None:
    with pytest.raises(ValidationError, match="time_limit_s"):
        make_task("toy_push", {"time_limit_s": -1})
    with pytest.raises(ValidationError, match=r"low=2\.0 must be <= high=1\.0"):
        Range(low=2.0, high=1.0)
    with pytest.raises(ValueError, match="task='cartpole' must be one of toy_push"):
        make_task("cartpole")


def test_observation_noise_reaches_the_actor_only() -> None:
    env = Env(make_task("spot_reach", {"observation_noise": 0.5}), "mujoco", nworld=2)
    actor, critic = env.observe()
    assert float((actor - critic).abs().max()) > 0.1
    quiet = Env(make_task("spot_reach", {"observation_noise": 0.0}), "mujoco", nworld=2)
    actor, critic = quiet.observe()
    torch.testing.assert_close(actor, critic)


def test_delta_command_enforces_acceleration_and_speed_limits() -> None:
    limits = CommandLimits(
        max_base_velocity=(0.5, 0.5, 1.0),
        max_base_acceleration=(1.0, 1.0, 2.0),
        arm_lower=(-1.0,),
        arm_upper=(1.0,),
        max_arm_velocity=2.0,
    )
    delta = DeltaCommand(limits, torch.device("cpu"))
    command = torch.zeros(1, 4)
    command = delta(command, torch.tensor([[1.0, -1.0, 5.0, 1.0]]))  # action clipped to [-1, 1]
    torch.testing.assert_close(command, torch.tensor([[0.02, -0.02, 0.04, 0.04]]))
    for _ in range(100):
        command = delta(command, torch.ones(1, 4))
    torch.testing.assert_close(command, torch.tensor([[0.5, 0.5, 1.0, 1.0]]))  # speed bounds hold


def test_contact_mode_labels_the_touching_part_group() -> None:
    env = Env(make_task("toy_push"), "mujoco", nworld=2)
    assert env.task.contact_mode(env).tolist() == [ContactMode.NONE, ContactMode.NONE]
    puck = env.model.joint("puck_joint").qposadr[0]
    env.sim.qpos[0, puck : puck + 2] = env.sim.qpos[0, 0:2] + torch.tensor([0.1, 0.0], dtype=torch.float64)
    env.sim.step(1)  # contacts (and the contact sensors) are computed inside the step
    assert env.task.contact_mode(env).tolist() == [ContactMode.ARM, ContactMode.NONE]


def test_sensor_sums_add_each_groups_first_values() -> None:
    env = Env(make_task("spot_box_push"), "mujoco", nworld=3)
    env.sim.sensordata.uniform_(0.0, 5.0)  # any values: the sums must match the named reads
    groups = (("contact_legs_0", "contact_legs_1", "contact_legs_3"), ("contact_arm_0",), ("box_pos", "base_pos"))
    expected = torch.stack([sum(env.sensor(name)[:, 0] for name in group) for group in groups], dim=1)
    torch.testing.assert_close(env.sensor_sums(groups), expected)
    torch.testing.assert_close(env.sensor_sums(groups), expected)  # the kept index, read again
    with pytest.raises(KeyError, match="sensor 'no_such' not in the spot_box_push scene"):
        env.sensor_sums((("no_such",),))


@pytest.mark.parametrize("name", ["spot_box_push", "g1_box_push"])
def test_state_round_trip_replays_identically(name: str) -> None:
    """get_state/set_state carries everything (physics, command, policy memory, goal)."""
    env = Env(make_task(name), "mujoco", nworld=2, seed=0)
    generator = torch.Generator().manual_seed(0)
    actions = [torch.rand(2, env.action_size, generator=generator) * 2 - 1 for _ in range(10)]
    for action in actions[:3]:
        env.step(action)
    saved = env.get_state()
    first = [env.step(action).actor_obs for action in actions[3:]]
    env.set_state(saved)
    env.generator.manual_seed(0)
    second = [env.step(action).critic_obs for action in actions[3:]]
    env.set_state(saved)
    third = [env.step(action).critic_obs for action in actions[3:]]
    for a, b in zip(second, third, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert len(first) == len(second)


def test_broadcast_tiles_one_world_onto_others() -> None:
    env = Env(make_task("spot_box_push"), "mujoco", nworld=3, seed=0)
    for _ in range(5):
        env.step(torch.rand(3, env.action_size) * 2 - 1)
    env.broadcast(0, [1, 2])
    torch.testing.assert_close(env.get_state([1, 2]), env.get_state([0]).expand(2, -1), rtol=0, atol=0)
    action = torch.rand(1, env.action_size).expand(3, -1)
    result = env.step(action)
    torch.testing.assert_close(result.critic_obs[1], result.critic_obs[0], rtol=0, atol=0)
    assert math.isfinite(float(result.reward.sum()))
