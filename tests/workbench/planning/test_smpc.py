"""The SMPC planner: splines, warm-start shifting, tile-wise elites, live weights, invalid
rollouts, settings validation, and closed-loop success on the CPU backend."""

from __future__ import annotations

import pytest
import torch
from pydantic import ValidationError

from costs.registry import cost_model
from costs.toy_push import ToyPushCost
from tasks.env import Env
from tasks.registry import make_task
from workbench.planning.loop import PlanningLoop
from workbench.planning.sim_spec import SimSpec
from workbench.planning.smpc import SMPC, PlannerConfig
from workbench.planning.splines import Spline

CPU = torch.device("cpu")


def test_spline_reproduces_constant_and_linear_knots() -> None:
    spline = Spline(horizon=50, control_points=10, device=CPU)
    constant = torch.full((10, 2), 0.3)
    torch.testing.assert_close(spline.actions(constant), torch.full((50, 2), 0.3))
    ramp_knots = torch.linspace(-1, 1, 10)[:, None]
    torch.testing.assert_close(spline.actions(ramp_knots)[:, 0], torch.linspace(-1, 1, 50), atol=1e-5, rtol=0)


def test_warm_start_shift_moves_the_trajectory_forward_and_holds_the_end() -> None:
    spline = Spline(horizon=11, control_points=11, device=CPU)  # one knot per step: exact
    knots = torch.arange(11, dtype=torch.float32)[:, None] / 10
    shifted = spline.shifted_knots(knots, steps=3)
    expected = torch.clamp(torch.arange(11) + 3, max=10).float()[:, None] / 10
    torch.testing.assert_close(shifted, expected, atol=1e-5, rtol=0)


def _toy_planner(samples: int = 8, tiles: int = 2, **settings: object) -> tuple[SMPC, Env]:
    task = make_task("toy_push")
    config = PlannerConfig(samples_per_tile=samples, horizon_steps=20, control_points=5, execution_steps=5, **settings)
    env = Env(task, "mujoco", nworld=samples * tiles, seed=1)
    plant = Env(task, "mujoco", nworld=tiles, seed=2, model=env.model)
    return SMPC(config, env, cost_model("toy_push"), tiles=tiles), plant


def test_elite_is_the_cheapest_rollout_of_each_tile() -> None:
    smpc, plant = _toy_planner()
    plan = smpc.plan(plant.get_state())
    assert plan.costs.shape == (2, 8)
    torch.testing.assert_close(plan.elite, torch.argmin(plan.costs, dim=1))
    # The committed actions are the elite's, and the new warm start comes from it (PS).
    assert plan.actions.shape == (2, 20, 2)
    assert plan.state_after_execution.shape[0] == 2


@pytest.mark.parametrize("optimizer", ["ps", "cem", "mppi"])
def test_update_rules_share_sampling_and_differ_in_the_mean(optimizer: str) -> None:
    smpc, _ = _toy_planner(optimizer={"name": optimizer})
    knots = torch.zeros(2, 8, 5, 2)
    knots[:, 3] = 1.0  # sample 3 is the best in both tiles
    costs = torch.arange(16, dtype=torch.float32).reshape(2, 8) + 10
    costs[:, 3] = 0.0
    costs[1, 5] = float("inf")  # invalid rollouts never contribute
    mean = smpc.update(knots, costs)
    if optimizer == "ps":
        torch.testing.assert_close(mean, torch.ones(2, 5, 2))
    else:
        assert bool(torch.isfinite(mean).all()) and float(mean.min()) > 0  # pulled towards sample 3


def test_weight_edit_reaches_the_next_plan_without_rebuilding() -> None:
    smpc, plant = _toy_planner()
    weights = smpc.weights
    pointer = weights.data_ptr()
    before = smpc.plan(plant.get_state()).costs
    smpc.reset_warm_start()
    smpc.generator.manual_seed(0)
    smpc.set_weights({"puck_to_goal": 0.0, "pusher_behind_puck": 0.0, "effort": 0.0})
    assert smpc.weights.data_ptr() == pointer  # the same tensor, edited in place
    after = smpc.plan(plant.get_state()).costs
    assert float(after.abs().max()) == 0.0 and float(before.abs().max()) > 0.0
    with pytest.raises(ValidationError, match="puck_to_goal"):
        smpc.set_weights({"puck_to_goal": 1e6})  # above the field's bound


class _PoisonedCost(ToyPushCost):
    """Returns NaN for world 1's terms: the planner must discard that rollout."""

    def terms(self, env: Env) -> torch.Tensor:
        terms = super().terms(env)
        terms[1] = float("nan")
        return terms


def test_non_finite_rollouts_get_infinite_cost_and_are_never_chosen() -> None:
    smpc, plant = _toy_planner(tiles=1)
    smpc.cost = _PoisonedCost()
    plan = smpc.plan(plant.get_state()[:1])
    assert plan.costs[0, 1] == float("inf")
    assert plan.invalid == 1
    assert int(plan.elite[0]) != 1


def test_invalid_planner_settings_name_the_field() -> None:
    with pytest.raises(ValidationError, match=r"execution_steps \(N_e=60\) must be <= planner.horizon_steps \(T=50\)"):
        PlannerConfig(execution_steps=60)
    with pytest.raises(ValidationError, match="samples_per_tile"):
        PlannerConfig(samples_per_tile=0)
    with pytest.raises(ValidationError, match=r"sigma_min=1\.5 must be <= planner\.sigma_max=1\.0"):
        PlannerConfig(sigma_min=1.5)
    smpc, _ = _toy_planner()
    with pytest.raises(ValueError, match="tiles x samples_per_tile = 3 x 8 = 24"):
        SMPC(smpc.config, smpc.env, smpc.cost, tiles=3)


@pytest.mark.slow
@pytest.mark.parametrize(("task", "episodes"), [("toy_push", 6), ("spot_reach", 4)])
def test_smpc_solves_the_task_on_cpu_with_few_samples(task: str, episodes: int) -> None:
    loop = PlanningLoop(
        make_task(task), cost_model(task), PlannerConfig(samples_per_tile=32), SimSpec("mujoco"), parallel=2
    )
    stats = loop.run(episodes, progress=False)
    print(task, stats.summary())
    assert stats.episodes == episodes
    assert stats.success_rate >= 0.75
    assert stats.invalid_rollouts == 0


def _toy_loop() -> PlanningLoop:
    return PlanningLoop(make_task("toy_push"), cost_model("toy_push"), PlannerConfig(samples_per_tile=16), parallel=2)


def test_a_wall_clock_cap_counts_the_running_episodes_as_unfinished() -> None:
    loop = _toy_loop()
    stats = loop.run(1000, progress=False, max_wall_s=1.0)
    summary = stats.summary()
    assert stats.unfinished == 2  # both worlds were mid-episode: 1000 cannot finish in a second
    assert summary["unfinished"] == 2
    assert summary["plant_s_at_cut"] == pytest.approx(stats.simulated_s, abs=0.01) and stats.simulated_s > 0
    assert summary["success_rate_if_unfinished_fail"] == round(stats.successes / (stats.episodes + 2), 4)
    with pytest.raises(ValueError, match="max_wall_s=0"):
        loop.run(1, progress=False, max_wall_s=0)


def test_an_uncapped_run_reports_no_unfinished_episodes() -> None:
    loop = _toy_loop()
    summary = loop.run(2, progress=False).summary()
    assert summary["episodes"] == 2
    assert "unfinished" not in summary


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("task", ["toy_push", "spot_box_push"])
def test_captured_control_step_plans_like_the_eager_one(task: str) -> None:
    """The CUDA graph of the control step must compute what the eager step computes.

    Not bit for bit: MuJoCo Warp accumulates contact and constraint terms with float
    atomics on CUDA, whose order varies, so two eager plans from one state differ as well
    (toy_push: 0.0068 in a cost of about 6, 0.11%, as much as captured and eager differed;
    box push 3e-5). A broken capture (a stale buffer replayed, a kernel left out) plans
    from other states and is off by far more. So costs agree to 1%, and each elite the
    graph picks costs, in the eager plan, within 1% of the eager elite (near-ties may swap
    which sample wins). The warm start is forgotten before the second plan, the graph's
    first replay, so a swapped elite in the first cannot move where the second samples."""
    config = PlannerConfig(samples_per_tile=16, horizon_steps=20, control_points=5, execution_steps=5)
    plans = []
    for capture in (True, False):
        env = Env(make_task(task), "warp", nworld=2 * 16, seed=3)
        smpc = SMPC(config, env, cost_model(task), tiles=2, seed=5, capture=capture)
        start = env.get_state(torch.tensor([0, 16]))
        first = smpc.plan(start)
        smpc.reset_warm_start()
        plans.append([first, smpc.plan(start)])
    for captured, eager in zip(*plans, strict=True):
        torch.testing.assert_close(captured.costs, eager.costs, rtol=1e-2, atol=1e-4)
        chosen = eager.costs.gather(1, captured.elite[:, None]).squeeze(1)
        torch.testing.assert_close(chosen, eager.costs.min(dim=1).values, rtol=1e-2, atol=1e-4)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_smpc_solves_the_toy_task_with_a_captured_plant_on_cuda() -> None:
    """The plant steps as one CUDA graph; worlds restarted between replays must go on."""
    loop = PlanningLoop(
        make_task("toy_push"), cost_model("toy_push"), PlannerConfig(samples_per_tile=32), SimSpec("warp"), 2
    )
    stats = loop.run(6, progress=False)
    assert stats.episodes == 6
    assert stats.success_rate >= 0.75


def test_a_rollout_solver_cap_changes_the_sample_worlds_only() -> None:
    config = PlannerConfig(samples_per_tile=4, horizon_steps=10, control_points=3, execution_steps=2)
    loop = PlanningLoop(make_task("toy_push"), cost_model("toy_push"), config, SimSpec.of(rollout_solver_iterations=3))
    assert loop.rollouts.model.opt.iterations == 3
    assert loop.plant.model.opt.iterations == make_task("toy_push").build_model().opt.iterations != 3
    plan = loop.smpc.plan(loop.plant.get_state())
    assert torch.isfinite(plan.costs).all()


def test_coarser_rollout_substeps_change_the_sample_worlds_only_and_keep_the_control_step() -> None:
    config = PlannerConfig(samples_per_tile=4, horizon_steps=10, control_points=3, execution_steps=2)
    loop = PlanningLoop(make_task("toy_push"), cost_model("toy_push"), config, SimSpec.of(rollout_substeps=1))
    assert (loop.rollouts.physics_substeps, loop.rollouts.model.opt.timestep) == (1, 0.02)
    assert (loop.plant.physics_substeps, loop.plant.model.opt.timestep) == (2, 0.01)
    plan = loop.smpc.plan(loop.plant.get_state())
    assert torch.isfinite(plan.costs).all()
    # one coarse step moves a world as far as the plant's two fine ones (the same command)
    fine = loop.plant
    coarse = Env(make_task("toy_push"), nworld=1, model=loop.rollouts.model, physics_substeps=1)
    fine.set_state(coarse.get_state())
    action = torch.full((1, fine.action_size), 0.5)
    for _ in range(25):
        fine.step(action)
        coarse.step(action)
    torch.testing.assert_close(coarse.sim.qpos, fine.sim.qpos, atol=0.02, rtol=0)
    with pytest.raises(ValueError, match="physics_substeps=3"):
        Env(make_task("toy_push"), physics_substeps=3)  # 3 x 0.01 s is not a 0.02 s control step


@pytest.mark.slow
def test_compiled_control_step_plans_like_the_eager_one_at_any_world_count() -> None:
    """`--compile-step` fuses the step's torch parts (inductor) around MuJoCo's own call: it
    must compute what the eager step computes, to float32 rounding (fused arithmetic may
    round differently, so not bit for bit; a stale input or a step part left out plans from
    other states and is off by far more), and keep doing so at a second world count, the
    page's adaptive K, which recompiles once with the world count dynamic."""
    task = make_task("spot_box_push")
    for samples in (4, 6):
        config = PlannerConfig(samples_per_tile=samples, horizon_steps=10, control_points=4, execution_steps=5)
        plans = []
        for compiled in (True, False):
            env = Env(task, "mujoco", nworld=samples, seed=3, compile_fused=compiled)
            smpc = SMPC(config, env, cost_model("spot_box_push"), seed=5)
            start = env.get_state(torch.tensor([0]))
            plans.append([smpc.plan(start) for _ in range(3)])  # eager, compiling, compiled
        for compiled, eager in zip(*plans, strict=True):
            torch.testing.assert_close(compiled.costs, eager.costs, rtol=1e-4, atol=1e-4)
            torch.testing.assert_close(compiled.actions, eager.actions, rtol=1e-4, atol=1e-4)


@pytest.mark.slow
def test_rebuilt_compiled_planners_reuse_one_compilation() -> None:
    """The page rebuilds its planner at every K it tries and tune at every trial: more
    rebuilds than dynamo's recompile limit (8), past which a fullgraph compilation raises
    instead of planning, so a rebuild must reuse the compilation, not add one."""
    task = make_task("spot_box_push")
    config = PlannerConfig(samples_per_tile=4, horizon_steps=6, control_points=3, execution_steps=3)
    for rebuild, samples in enumerate((4, 6, 5, 7, 4, 8, 3, 6, 9, 5, 4)):
        env = Env(task, "mujoco", nworld=samples, seed=rebuild, compile_fused=True)
        smpc = SMPC(config.model_copy(update={"samples_per_tile": samples}), env, cost_model("spot_box_push"))
        start = env.get_state(torch.tensor([0]))
        for _ in range(2):  # eager, then compiled
            assert torch.isfinite(smpc.plan(start).costs).all()


def test_a_compiled_step_is_for_the_cpu_backend_and_needs_a_compiler(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ValueError, match="compile_step is for the mujoco backend, not warp"):
        SimSpec("warp", compile_step=True)
    monkeypatch.setenv("CXX", "no-such-compiler++")
    with pytest.raises(ValueError, match="'no-such-compiler\\+\\+' is not on PATH"):
        SimSpec.of(compile_step=True)
    monkeypatch.delenv("CXX")
    assert SimSpec.of(compile_step=True).execution() == {"compile_step": True}
    assert SimSpec.of().execution() == {}
