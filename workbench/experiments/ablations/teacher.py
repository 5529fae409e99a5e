"""The SMPC teacher on the very episodes a policy is evaluated on (the paper's Q1).

`rl.run.evaluate_checkpoint(checkpoint, E, backend, seed)` builds `Env(task, backend,
nworld=E, seed=seed)` (E <= 64) and resets every world once more before its first
batch. Building that same Env and resetting it once gives those initial states; the
teacher's plant is set to them (physics, goal, object randomisation) before the
planning loop of `smpc2rl plan` runs, so both sides start each episode from the same
state. The start distances are returned so a caller can check them against the
evaluation's own episode records, and each episode's outcome in world order, so the two
sides can be compared on the episodes both solved.
"""

from __future__ import annotations

import torch

from costs.registry import cost_model
from tasks.env import Env
from tasks.registry import make_task
from tasks.sim import Backend
from workbench.planning.loop import PlanningLoop
from workbench.presets import Preset

# evaluate_checkpoint steps at most this many episodes side by side; a larger evaluation
# is split into blocks of its own seeds so each block's initial states can be matched.
EVALUATION_WORLDS = 64


def evaluation_starts(preset: Preset, backend: Backend, episodes: int, seed: int) -> Env:
    """An Env in the initial states of `evaluate_checkpoint(..., episodes, backend, seed)`."""
    if not 1 <= episodes <= EVALUATION_WORLDS:
        raise ValueError(f"episodes={episodes} must lie in [1, {EVALUATION_WORLDS}] for one block")
    env = Env(make_task(preset.task, preset.task_config), backend, nworld=episodes, seed=seed)
    env.reset()
    return env


def start_distances(env: Env) -> list[float]:
    """Object (or base) to goal, planar: what `rl.episodes.EpisodeRecord.start_distance_m` records."""
    sensor = f"{env.task.object_body}_pos" if env.task.object_body else "base_pos"
    return (env.sensor(sensor)[:, :2] - env.goal[:, :2]).norm(dim=1).tolist()


def teacher_on_episodes(preset: Preset, backend: Backend, episodes: int, seed: int, planner_seed: int) -> dict:
    """Plan `episodes` episodes side by side from the evaluation's initial states."""
    starts = evaluation_starts(preset, backend, episodes, seed)
    loop = PlanningLoop(
        make_task(preset.task, preset.task_config),
        cost_model(preset.task, preset.weights),
        preset.planner,
        backend,
        parallel=episodes,
        seed=planner_seed,
    )
    worlds = torch.arange(episodes, device=loop.plant.device)
    for name, values in starts.sim.model_fields.items():
        loop.plant.sim.model_fields[name][:] = values.to(loop.plant.sim.model_fields[name])
    loop.plant.sim.refresh_constants()
    loop.plant.set_state(starts.get_state())
    loop.smpc.reset_warm_start(worlds)
    loop.assembly.share_objects(worlds)
    planted = start_distances(loop.plant)
    stats = loop.run(episodes, progress=False)
    ended = {outcome.world: (outcome.succeeded, outcome.length_s) for outcome in stats.episode_outcomes}
    outcomes = [ended.get(world, (False, None)) for world in range(episodes)]
    return {
        **stats.summary(),
        "completion_times_s": stats.completion_times_s,
        "start_distances_m": planted,
        "episode_success": [success for success, _ in outcomes],
        "episode_time_s": [time_s for _, time_s in outcomes],
    }
