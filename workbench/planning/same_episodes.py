"""The SMPC teacher on the very episodes a policy is evaluated on, and the two compared.

The paper's claim is that the student finishes sooner than its teacher. Timing each on
its own draw of episodes compares two samples; here the teacher plans the episodes
`tasks.episode_starts.draw(task, episodes, seed)` gives, the same ones
`rl.run.evaluate_checkpoint` evaluates a policy on with that seed, and `paired` compares
the two episode by episode. The teacher's side costs far more than the policy's (a K=32
CPU teacher plans 100 box pushes in about half an hour), so `stored_teacher` takes it from
an earlier comparison's file when that file's episodes are provably the same ones.
"""

from __future__ import annotations

import json
from pathlib import Path

from costs.base import CostModel
from rl.completion import completion_times
from tasks import episode_starts
from tasks.base import Task
from tasks.files import read_document
from tasks.registry import make_task
from workbench.planning.loop import PlanningLoop
from workbench.planning.sim_spec import SimSpec
from workbench.planning.smpc import PlannerConfig


def teacher_on_episodes(
    task: Task,
    cost: CostModel,
    config: PlannerConfig,
    sim: SimSpec,
    episodes: int,
    seed: int,
    tiles: int,
    planner_seed: int = 0,
    progress: bool = True,
    max_wall_s: float | None = None,
) -> dict:
    """The planning loop's summary on the seed's episodes, plus each episode's completion
    time in episode order (None where it failed, diverged or was cut off)."""
    starts = episode_starts.draw(task, episodes, seed)
    loop = PlanningLoop(task, cost, config, sim, min(tiles, episodes), planner_seed)
    stats = loop.run(episodes, progress=progress, max_wall_s=max_wall_s, starts=starts)
    times: list[float | None] = [None] * episodes
    for outcome in stats.episode_outcomes:
        if outcome.succeeded:
            times[outcome.episode] = outcome.length_s
    return {**stats.summary(), "seed": seed, "draw": episode_starts.DRAW, "episode_times_s": times}


class StoredTeacherRefused(ValueError):
    """An earlier comparison's teacher cannot stand for this one: other episodes."""


def read_comparison(path: Path, seed: int, episodes: int) -> dict:
    """An earlier `eval --teacher-preset` result, refused (naming the file) unless it holds a
    teacher side with each episode's time for `seed`, drawn by today's rule, for at least
    `episodes` episodes: what can be checked before a policy's evaluation is run."""
    try:
        stored = json.loads(read_document(path))
    except (OSError, ValueError) as error:
        raise StoredTeacherRefused(f"--teacher-result {path}: {error}") from error
    teacher = stored.get("teacher_on_same_episodes") if isinstance(stored, dict) else None
    if not isinstance(teacher, dict) or not isinstance(teacher.get("episode_times_s"), list):
        raise StoredTeacherRefused(f"--teacher-result {path}: no teacher_on_same_episodes with episode_times_s in it")
    _refuse_other_episodes(path, teacher, seed, episodes)
    return stored


def _refuse_other_episodes(path: Path, teacher: dict, seed: int, episodes: int) -> None:
    for field, found, wanted in (
        ("seed", teacher.get("seed"), seed),
        ("draw", teacher.get("draw"), episode_starts.DRAW),
    ):
        if found != wanted:
            raise StoredTeacherRefused(f"--teacher-result {path}: {_difference(field, found, wanted)}")
    if len(teacher["episode_times_s"]) < episodes:
        count = len(teacher["episode_times_s"])
        raise StoredTeacherRefused(f"--teacher-result {path}: {count} episodes, this evaluation runs {episodes}")


def stored_teacher(path: Path, stored: dict, task: str, task_config: dict, seed: int, episodes: int) -> dict:
    """The teacher's side of `stored` (`read_comparison(path, seed, episodes)`, which
    checked its seed, draw rule and episode count) for the first `episodes` of `seed`'s
    episodes of `task` under `task_config`. Refused unless the file names the same task and
    the same evaluated task config (ranges, randomisation and all): with those, a longer
    draw's first episodes are a shorter one's, so a prefix is the same episodes. The task
    configs are compared as the task reads them, defaults filled in: a file written before
    a field with a neutral default existed (the deployment randomisation, say) still
    stands for the same episodes."""
    teacher = stored["teacher_on_same_episodes"]  # its seed, draw and count checked on reading
    if stored.get("task") != task:
        raise StoredTeacherRefused(f"--teacher-result {path}: {_difference('task', stored.get('task'), task)}")
    found, wanted = _effective(task, stored.get("task_config")), _effective(task, task_config)
    if found != wanted:
        raise StoredTeacherRefused(f"--teacher-result {path}: {_difference('task_config', found, wanted)}")
    times = teacher["episode_times_s"][:episodes]
    solved = completion_times(t for t in times if t is not None)
    return {
        "episodes": episodes,
        "success_rate": solved.count / episodes,
        **solved.rounded(),
        "seed": seed,
        "draw": episode_starts.DRAW,
        "episode_times_s": times,
        "planner": stored.get("teacher_preset"),
        "taken_from": str(path),
    }


def _effective(task: str, task_config: object) -> object:
    """`task_config` as `task` reads it (every default filled in, the fields that change
    only the actor's view left out), or as it is where the task refuses it (then the
    comparison names the first field that differs)."""
    if not isinstance(task_config, dict):
        return task_config
    try:
        config = make_task(task, task_config).config
    except ValueError:
        return task_config
    return config.model_dump(mode="json", exclude=set(config.actor_view_fields))


def _difference(field: str, found: object, wanted: object) -> str:
    """Which value differs, down to the first differing key of a task config."""
    if isinstance(found, dict) and isinstance(wanted, dict):
        missing = object()
        for key in sorted({*found, *wanted}):
            one, other = found.get(key, missing), wanted.get(key, missing)
            if one is missing or other is missing:
                return (
                    f"its {field}.{key} is {'absent' if one is missing else json.dumps(one)}, this evaluation's is "
                    + ("absent" if other is missing else json.dumps(other))
                )
            if one != other:
                return _difference(f"{field}.{key}", one, other)
    return f"its {field} is {json.dumps(found)}, this evaluation's is {json.dumps(wanted)}"


def paired(policy_times_s: list[float | None], teacher_times_s: list[float | None]) -> dict:
    """Both sides on the episodes both solved (each side's own successes alone would favour
    the side that fails the hard ones): means, spreads, the policy's time as a share of
    the teacher's, and how often the policy finished first."""
    if len(policy_times_s) != len(teacher_times_s):
        raise ValueError(f"{len(policy_times_s)} policy episodes against {len(teacher_times_s)} teacher episodes")
    both = [(p, t) for p, t in zip(policy_times_s, teacher_times_s, strict=True) if p is not None and t is not None]
    if not both:
        return {"episodes_both_solved": 0}
    policy = completion_times(p for p, _ in both)
    teacher = completion_times(t for _, t in both)
    return {
        "episodes_both_solved": len(both),
        "policy_time_mean_s": round(policy.mean_s, 3),
        "policy_time_std_s": round(policy.std_s, 3),
        "teacher_time_mean_s": round(teacher.mean_s, 3),
        "teacher_time_std_s": round(teacher.std_s, 3),
        "policy_time_ratio": round(policy.mean_s / teacher.mean_s, 3),
        "policy_faster_share": round(sum(p < t for p, t in both) / len(both), 3),
    }
