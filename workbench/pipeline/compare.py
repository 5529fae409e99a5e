"""A trained policy beside its SMPC teacher, one episode pair at a time: the Compare panel's work.

The paper's claim is that the student finishes sooner than its teacher. The page shows it
episode by episode: both start from the same row of `tasks.episode_starts.draw(task,
episodes, seed)` (object randomisation included), the policy acting on a one-world env
and the teacher planning on a one-tile `PlanningLoop`, each on the page's `SimSpec`. A pair
comes back as two recorded qpos trajectories and their outcomes, which the page then
plays side by side at real time, so neither has to run live. With the seed of
`smpc2rl eval` (100 by default) the episodes are the ones eval scores the policy on.

Nothing here knows of viser: `tests/workbench/pipeline/test_compare.py` drives it directly.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from costs.base import CostModel
from deploy.sim2sim import ExportedPolicy, policy_metadata
from rl.completion import CompletionTimes, completion_times
from rl.run import load_actor
from tasks import episode_starts
from tasks.base import Task
from tasks.env import Env, StepResult
from tasks.files import read_document
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from workbench.planning.loop import PlanningLoop
from workbench.planning.same_episodes import paired
from workbench.planning.sim_spec import SimSpec
from workbench.planning.smpc import PlannerConfig
from workbench.presets import InvalidPreset, Preset, load_preset

EXPORTED_SUFFIXES = (".onnx", ".ts.pt")  # `smpc2rl export-policy` writes these, with a .json beside


class Cancelled(Exception):
    """The caller asked to stop while an episode pair was being computed."""


@dataclass(frozen=True)
class Policy:
    """A trained actor, ready to act, and what it was trained on."""

    path: Path
    act: Callable[[torch.Tensor], torch.Tensor]  # (1, actor obs) on any device -> (1, action) on the host
    task: str
    task_config: dict
    preset: str | None  # the preset the run was trained from, by name and content hash
    preset_hash: str | None


@dataclass(frozen=True)
class Side:
    """One side of a pair: its recorded configurations, from the start row to the end."""

    qpos: np.ndarray  # (steps + 1, nq)
    succeeded: bool
    length_s: float
    outcome: str  # success, crash, time limit or diverged

    @property
    def completion_time_s(self) -> float | None:
        return self.length_s if self.succeeded else None


@dataclass(frozen=True)
class EpisodePair:
    episode: int  # the row of the seed's episode starts
    policy: Side
    teacher: Side
    goal: np.ndarray  # (3,)
    object_size_scale: float  # the episode's randomised object size (drawn to scale)


def load_policy(path: Path) -> Policy:
    """A `checkpoint.pt` / `best.pt` of a run, or a file of `smpc2rl export-policy` (its
    metadata names the task; the run's preset comes from there or from `run.json`)."""
    if path.name.endswith(EXPORTED_SUFFIXES):
        metadata = policy_metadata(path)
        exported = ExportedPolicy(path)
        return Policy(
            path, _no_grad(exported), metadata["task"], metadata["task_config"], metadata.get("preset"),
            metadata.get("preset_hash"),
        )  # fmt: skip
    if path.suffix != ".pt":
        raise ValueError(f"{path}: a policy is a run's checkpoint (.pt) or an exported policy (.onnx, .ts.pt)")
    actor, state = load_actor(path)
    run_file = path.parent / "run.json"
    run = json.loads(read_document(run_file)) if run_file.exists() else {}
    return Policy(path, _no_grad(actor), state["task"], state["task_config"], run.get("preset"), run.get("preset_hash"))


def provenance_of(path: Path) -> dict | None:
    """What trained a policy file (commit, seed, backend, library versions; `rl.provenance`),
    read from its run's `run.json` or its export metadata without loading the policy;
    None where it predates the record."""
    if path.name.endswith(EXPORTED_SUFFIXES):
        return policy_metadata(path).get("provenance")
    run_file = path.parent / "run.json"
    run = json.loads(read_document(run_file)) if run_file.exists() else {}
    return {key: run[key] for key in ("code_version", "seed", "backend", "libraries") if key in run} or None


def _no_grad(module: Callable[[torch.Tensor], torch.Tensor]) -> Callable[[torch.Tensor], torch.Tensor]:
    """The actor on the host, as loaded (one world's observation is too small to move to a GPU)."""

    def act(observation: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return module(observation.cpu())

    return act


def trained_preset(policy: Policy, folders: tuple[Path, ...]) -> Preset:
    """The preset the policy was trained from, found by name in `folders` and checked by
    content hash (a frozen preset is named after its hash, so an edit cannot pass for it)."""
    if policy.preset is None or Path(policy.preset).name != policy.preset:
        raise InvalidPreset(f"{policy.path}: its run names no preset file name ({policy.preset!r})")
    for folder in folders:
        path = folder / f"{policy.preset}.json"
        if path.is_file():
            preset = load_preset(path)
            if policy.preset_hash is None or preset.content_hash == policy.preset_hash:
                return preset
    listed = ", ".join(str(folder) for folder in folders)
    raise InvalidPreset(f"preset {policy.preset} (hash {policy.preset_hash}) of {policy.path.name} is not in {listed}")


class Comparison:
    """N episode pairs of one policy and one teacher; `pair(i)` computes the i-th."""

    def __init__(
        self,
        policy: Policy,
        cost: CostModel,
        planner: PlannerConfig,
        sim: SimSpec,
        episodes: int,
        seed: int = 100,
        planner_seed: int = 0,
    ) -> None:
        """The teacher plans the policy's task as trained (its task config), with `cost` and
        `planner` (the page's live settings, or the run's preset), on `sim` (the page's
        simulators: its plant is the policy's, its sample worlds the teacher's)."""
        self.policy = policy
        self.task: Task = make_task(policy.task, policy.task_config)
        self.starts = episode_starts.draw(self.task, episodes, seed)
        self.env = Env(self.task, sim.backend, nworld=1, seed=seed, device=sim.device)
        self.loop = PlanningLoop(self.task, cost, planner, sim, parallel=1, seed=planner_seed)

    @property
    def episodes(self) -> int:
        return self.starts.shape[0]

    def pair(self, episode: int, should_stop: Callable[[], bool] = lambda: False) -> EpisodePair:
        """Both sides from start row `episode`; raises `Cancelled` once `should_stop()` says so."""
        row = self.starts[episode : episode + 1]
        policy = self._policy_episode(row, should_stop)
        goal = self.env.goal[0].cpu().numpy().copy()
        scale = float(self.env.scales[0, 1])
        teacher = self._teacher_episode(row, policy.qpos[0], should_stop)
        return EpisodePair(episode, policy, teacher, goal, scale)

    def _policy_episode(self, row: torch.Tensor, should_stop: Callable[[], bool]) -> Side:
        """As `rl.evaluation.evaluate` runs it: no exploration noise, to the first end."""
        env = self.env
        actor_obs, _ = env.start(row)
        frames = [_qpos(env)]
        for _ in range(self.task.config.max_steps):
            if should_stop():
                raise Cancelled
            result = env.step(self.policy.act(actor_obs).to(env.device))
            frames.append(_qpos(env))
            if bool(result.terminated[0] | result.truncated[0]):
                break
            actor_obs = result.actor_obs
        succeeded = bool(result.success[0])
        return Side(np.stack(frames), succeeded, float(env.steps[0]) * CONTROL_DT, _outcome(result))

    def _teacher_episode(self, row: torch.Tensor, start_qpos: np.ndarray, should_stop: Callable[[], bool]) -> Side:
        """The planning loop's own episode (`run(..., starts=)`: its replans, divergence check
        and outcome), with the plant's configuration recorded after every step it takes."""
        plant = self.loop.plant
        frames = [start_qpos]

        def record(_: StepResult) -> None:
            frames.append(_qpos(plant))
            if should_stop():
                raise Cancelled

        stats = self.loop.run(1, progress=False, starts=row, on_step=record)
        (ending,) = stats.episode_outcomes
        steps = round(ending.length_s / CONTROL_DT)  # the loop finishes its N_e steps past the end
        if ending.succeeded:
            outcome = "success"
        else:
            outcome = "diverged" if stats.diverged else "crash" if stats.crashes else "time limit"
        return Side(np.stack(frames[: steps + 1]), ending.succeeded, ending.length_s, outcome)


def _qpos(env: Env) -> np.ndarray:
    """A copy: on the CPU backend the tensor is a view of the simulator's own memory."""
    return env.sim.qpos[0].double().cpu().numpy().copy()


def _outcome(result: StepResult) -> str:
    if bool(result.success[0]):
        return "success"
    if bool(result.crashed[0]):
        return "crash"
    return "time limit"


@dataclass(frozen=True)
class Summary:
    """The running table: each side on its own successes, and both on the episodes both solved."""

    episodes: int
    policy: CompletionTimes  # of its successes (their count is its successes)
    teacher: CompletionTimes
    paired: dict  # `same_episodes.paired`: ratio and policy-first share on the episodes both solved


def summarize(pairs: list[EpisodePair]) -> Summary:
    policy = [pair.policy.completion_time_s for pair in pairs]
    teacher = [pair.teacher.completion_time_s for pair in pairs]
    return Summary(
        episodes=len(pairs),
        policy=completion_times(t for t in policy if t is not None),
        teacher=completion_times(t for t in teacher if t is not None),
        paired=paired(policy, teacher),
    )


def histogram(pairs: list[EpisodePair], bins: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(edges, policy counts, teacher counts) of the solved episodes' completion times, on
    shared bins from the fastest success to the slowest (at least a control step wide)."""
    policy = [p.policy.length_s for p in pairs if p.policy.succeeded]
    teacher = [p.teacher.length_s for p in pairs if p.teacher.succeeded]
    solved = [*policy, *teacher] or [0.0]
    low, high = min(solved), max(solved)
    if high - low < CONTROL_DT:
        low, high = max(0.0, low - CONTROL_DT), high + CONTROL_DT
    edges = np.linspace(low, high + 1e-6, bins + 1)  # the slowest success falls inside the last bin
    return edges, np.histogram(policy, edges)[0], np.histogram(teacher, edges)[0]
