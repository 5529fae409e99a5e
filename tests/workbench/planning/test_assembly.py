"""The one planner assembly: rollout options reach the sample worlds only, every tile's
sample worlds carry its plant world's object, and the headless loop, tiled collection and
the page's planner make the same plan from the same seed."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from costs.registry import cost_model
from rl.dataset import DatasetError
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from workbench.collection.collect import Collector, CollectSettings, collect, open_dataset
from workbench.planning.assembly import assemble
from workbench.planning.live import LivePlanner
from workbench.planning.loop import PlanningLoop
from workbench.planning.sim_spec import RolloutOptions, SimSpec, integrator_name
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset

SMALL = PlannerConfig(samples_per_tile=8, horizon_steps=20, control_points=5, execution_steps=5)


def test_rollout_options_change_the_sample_worlds_only() -> None:
    task = make_task("toy_push")
    parts = assemble(
        task,
        cost_model("toy_push"),
        SMALL,
        tiles=2,
        sim=SimSpec(rollout=RolloutOptions(substeps=1, solver_iterations=3)),
    )
    assert parts.rollouts.nworld == 16 and parts.plant.nworld == 2
    assert parts.rollouts.physics_substeps == 1 and parts.rollouts.model.opt.timestep == pytest.approx(CONTROL_DT)
    assert parts.rollouts.model.opt.iterations == 3
    plain = task.build_model()
    assert parts.plant.model.opt.iterations == plain.opt.iterations
    assert parts.plant.model.opt.timestep == plain.opt.timestep


def test_a_rollout_integrator_reaches_the_sample_worlds_only() -> None:
    task = make_task("spot_reach")
    sim = SimSpec.of(rollout_integrator="euler")
    parts = assemble(task, cost_model("spot_reach"), SMALL, tiles=1, sim=sim)
    assert integrator_name(parts.rollouts.model) == "euler"
    assert integrator_name(parts.plant.model) == integrator_name(task.build_model()) == "implicitfast"
    assert sim.rollout.record() == {"rollout_integrator": "euler"}
    assert RolloutOptions().model(parts.plant.model) is parts.plant.model  # nothing set: the plant's own
    with pytest.raises(ValueError, match="rollout integrator 'eulr' is not one of euler"):
        RolloutOptions(integrator="eulr")


def test_every_tile_plans_with_its_plant_worlds_object() -> None:
    parts = assemble(make_task("toy_push"), cost_model("toy_push"), SMALL, tiles=3, seed=5)
    for name, values in parts.plant.sim.model_fields.items():
        grouped = parts.rollouts.sim.model_fields[name].view(3, 8, *values.shape[1:])
        torch.testing.assert_close(grouped, values[:, None].expand_as(grouped).to(grouped))


def test_loop_collector_and_live_planner_make_the_same_first_plan(tmp_path: Path) -> None:
    preset = Preset(name="toy_small", task="toy_push", planner=SMALL)
    task, cost = make_task("toy_push"), cost_model("toy_push")
    loop = PlanningLoop(task, cost, SMALL, SimSpec.of(rollout_substeps=1), parallel=1, seed=3)
    from_loop = loop.smpc.plan(loop.plant.get_state()).actions[0]
    settings = CollectSettings(samples=10, tiles=1, sim=SimSpec.of(rollout_substeps=1), seed=3, progress=False)
    collector = Collector(preset, settings, tmp_path, open_dataset(preset, settings, tmp_path))
    from_collector = collector.smpc.plan(collector.tile_state, record=True).actions[0]
    live = LivePlanner(
        task, cost, SMALL, SimSpec.of(rollout_substeps=1), seed=3, realtime=False, adaptive_samples=False
    )
    from_live = live.plan_now().actions
    torch.testing.assert_close(from_collector, from_loop, rtol=0, atol=0)
    torch.testing.assert_close(from_live, from_loop, rtol=0, atol=0)


def test_collection_records_its_rollout_options_and_a_resume_must_match(tmp_path: Path) -> None:
    preset = Preset(name="toy_small", task="toy_push", planner=SMALL)
    out = tmp_path / "coarse"
    coarse = CollectSettings(samples=20, tiles=2, sim=SimSpec.of(rollout_substeps=1), shard_samples=20, progress=False)
    manifest = collect(preset, coarse, out)
    assert manifest.samples >= 20 and manifest.planner["rollout_substeps"] == 1
    with pytest.raises(DatasetError, match="rollout options"):
        open_dataset(preset, CollectSettings(samples=40, tiles=2), out)
    euler = SimSpec.of(rollout_substeps=1, rollout_integrator="euler")
    with pytest.raises(DatasetError, match="rollout_integrator"):
        open_dataset(preset, CollectSettings(samples=40, tiles=2, sim=euler), out)
