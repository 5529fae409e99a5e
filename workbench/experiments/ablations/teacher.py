"""The SMPC teacher on the very episodes a policy is evaluated on (the paper's Q1).

`rl.run.evaluate_checkpoint(checkpoint, E, backend, seed)` evaluates on the episodes
`tasks.episode_starts.draw(task, E, seed)` gives; the teacher plans the same ones
(`workbench.planning.same_episodes`). The start distances are returned so a caller can
check them against the evaluation's own episode records, and each episode's outcome in
episode order, so the two sides can be compared on the episodes both solved.
"""

from __future__ import annotations

from costs.registry import cost_model
from tasks import episode_starts
from tasks.env import Env
from tasks.registry import make_task
from workbench.planning.same_episodes import teacher_on_episodes as plan_on_episodes
from workbench.planning.sim_spec import SimSpec
from workbench.presets import Preset

# A figure's evaluation runs in blocks of at most this many episodes, block b on seed
# EVAL_SEED + b, so a larger evaluation keeps the episodes of a smaller one.
EVALUATION_WORLDS = 64


def evaluation_starts(preset: Preset, episodes: int, seed: int) -> Env:
    """An Env in the initial states of `evaluate_checkpoint(..., episodes, backend, seed)`."""
    task = make_task(preset.task, preset.task_config)
    env = Env(task, "mujoco", nworld=episodes, seed=seed)
    env.start(episode_starts.draw(task, episodes, seed))
    return env


def start_distances(env: Env) -> list[float]:
    """Object (or base) to goal, planar: what `rl.episodes.EpisodeRecord.start_distance_m` records."""
    sensor = f"{env.task.object_body}_pos" if env.task.object_body else "base_pos"
    return (env.sensor(sensor)[:, :2] - env.goal[:, :2]).norm(dim=1).tolist()


def teacher_on_episodes(preset: Preset, sim: SimSpec, episodes: int, seed: int, planner_seed: int) -> dict:
    """Plan `episodes` episodes side by side from the evaluation's initial states."""
    result = plan_on_episodes(
        make_task(preset.task, preset.task_config),
        cost_model(preset.task, preset.weights),
        preset.planner,
        sim,
        episodes,
        seed,
        tiles=episodes,
        planner_seed=planner_seed,
        progress=False,
    )
    times = result.pop("episode_times_s")
    return {
        **result,
        "completion_times_s": [t for t in times if t is not None],
        "start_distances_m": start_distances(evaluation_starts(preset, episodes, seed)),
        "episode_success": [t is not None for t in times],
        "episode_time_s": times,
    }
