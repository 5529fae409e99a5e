"""The SMPC teacher on the very episodes a policy is evaluated on, and the two compared.

The paper's claim is that the student finishes sooner than its teacher. Timing each on
its own draw of episodes compares two samples; here the teacher plans the episodes
`tasks.episode_starts.draw(task, episodes, seed)` gives, the same ones
`rl.run.evaluate_checkpoint` evaluates a policy on with that seed, and `paired` compares
the two episode by episode.
"""

from __future__ import annotations

from costs.base import CostModel
from rl.completion import completion_times
from tasks import episode_starts
from tasks.base import Task
from tasks.sim import Backend
from workbench.planning.loop import PlanningLoop
from workbench.planning.smpc import PlannerConfig


def teacher_on_episodes(
    task: Task,
    cost: CostModel,
    config: PlannerConfig,
    backend: Backend,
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
    loop = PlanningLoop(task, cost, config, backend, min(tiles, episodes), planner_seed)
    stats = loop.run(episodes, progress=progress, max_wall_s=max_wall_s, starts=starts)
    times: list[float | None] = [None] * episodes
    for outcome in stats.episode_outcomes:
        if outcome.succeeded:
            times[outcome.episode] = outcome.length_s
    return {**stats.summary(), "seed": seed, "episode_times_s": times}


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
