"""Offline-to-online TD3 on the sparse task reward, in one readable loop (FastTD3 style).

The trainer owns what the agent (`rl.agent`) does not: the training and evaluation
environments, the online and expert buffers, the expert mixing and its phase-out, the
evaluation schedule, `metrics.jsonl`, checkpoints, resume and the wall-clock stop.
Many environments step together; every environment step adds one transition per world
to the online buffer and runs `gradient_steps` updates (fewer while a resume without
the buffer refills it: `refill_paced_updates`). While expert mixing is on, a
share `expert_fraction` of every batch comes from the SMPC dataset; it is switched off
for good the first time the evaluated success rate reaches `phase_out_threshold` (never
where that is null). Recovery data kept apart (`recovery_fraction`) keeps its share of
every batch throughout.
Under torchrun each rank is one data-parallel learner (`rl.distributed`): its own
environments and buffer, gradients averaged, rank 0 evaluating and checkpointing.
Only termination (success or crash) stops the bootstrap; a time-limit truncation
bootstraps from the true next observation, which the environment hands over before it
resets the world.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Iterator
from contextlib import closing, contextmanager
from pathlib import Path

import torch
from tqdm import tqdm

from rl.agent import TD3Agent
from rl.buffer import ExpertBuffer, MixedReplay, ReplayBuffer, transition_sizes
from rl.config import TD3Config
from rl.curves import TrainingCurves
from rl.dataset import DatasetError
from rl.distributed import SINGLE, Group
from rl.evaluation import Evaluation, evaluate
from rl.footprint import require_training_memory
from rl.nstep import NStepWindow, nstep_dataset
from rl.provenance import provenance
from tasks.base import Task
from tasks.env import Env
from tasks.files import replace_atomic
from tasks.records import append_record
from tasks.sim import Backend

log = logging.getLogger(__name__)

# The seeds a run derives from its own, so that no two of its random streams coincide.
# Each data-parallel rank steps its own environments and draws its own batches and noise
# (seed + RANK_SEED_STRIDE x rank); the evaluation environments draw other episodes than
# the exploration worlds' (that seed + EVALUATION_SEED_OFFSET). The stride exceeds the
# offset, so no rank's evaluation seed is another rank's exploration seed. Changing
# either value changes the numbers of every run of a given seed.
RANK_SEED_STRIDE = 1009
EVALUATION_SEED_OFFSET = 7


def synced_clock(device: torch.device) -> float:
    """The time once `device` has finished what was queued on it (GPU work is asynchronous)."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter()


class Trainer:
    def __init__(
        self,
        task: Task,
        config: TD3Config,
        out: Path,
        expert: dict[str, torch.Tensor] | None = None,
        recovery: dict[str, torch.Tensor] | None = None,
        backend: Backend = "mujoco",
        seed: int = 0,
        device: str | None = None,
        group: Group = SINGLE,
    ) -> None:
        """`expert`: the SMPC dataset's transitions (`rl.dataset.load_replay`), mixed in
        while `config.expert_mixing`; `recovery`: the teacher's transitions from the policy's
        states, kept apart from it and sampled for the whole run (`config.recovery_fraction`).
        `out` is the run folder of metrics and checkpoints.
        Nothing is built before the worlds and buffers are known to fit in memory
        (`rl.footprint`); the first `train()`'s wall-clock limit counts from here."""
        self._set_up_started: float | None = time.perf_counter()
        if abs(config.gamma - task.config.gamma) > 1e-12:
            raise ValueError(
                f"td3.gamma={config.gamma} must equal the task's gamma={task.config.gamma}: "
                "the crash penalty and the critic's bound both derive from it"
            )
        self.config = config
        self.out = out
        self.group = group
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        torch.manual_seed(seed)
        self.provenance = {**provenance(), "seed": seed, "backend": backend}  # what every checkpoint records
        seed += RANK_SEED_STRIDE * group.rank
        sim_device = str(self.device) if backend == "warp" and self.device.type == "cuda" else None
        # evaluation worlds: at most 64, or a quarter of the exploration worlds where there
        # are more (a GPU run evaluates 256 episodes in one batch for the time of 64)
        eval_worlds = min(config.eval_episodes, max(64, config.num_envs // 4))
        model = task.build_model()
        if recovery is not None and config.recovery_fraction == 0:
            raise ValueError(
                "a recovery buffer kept apart needs training.recovery_fraction > 0 (0: join it to the expert data)"
            )
        if recovery is None and config.recovery_fraction > 0:
            raise ValueError(f"training.recovery_fraction={config.recovery_fraction} needs a recovery dataset")
        expert_transitions = len(expert["reward"]) if expert is not None and config.expert_mixing else 0
        expert_transitions += len(recovery["reward"]) if recovery is not None else 0
        require_training_memory(task, config, backend, model, sim_device, self.device, eval_worlds, expert_transitions)
        self.env = Env(task, backend, nworld=config.num_envs, seed=seed, device=sim_device, model=model)
        if config.random_episode_start:
            # as rsl_rl's init_at_random_ep_len: a time limit bootstraps, so an episode cut
            # short costs nothing, and the replay stops holding every world at the same phase
            elapsed = torch.randint(
                0, task.config.max_steps, (config.num_envs,), generator=torch.Generator().manual_seed(seed)
            )
            self.env.steps.copy_(elapsed)
        eval_seed = seed + EVALUATION_SEED_OFFSET
        self.eval_env = Env(task, backend, nworld=eval_worlds, seed=eval_seed, model=self.env.model, device=sim_device)
        graphed = self.device.type == "cuda" and config.cuda_graph and not group.active
        # With cuda_graph, environment steps are replayed graphs too (where the simulator is on CUDA)
        self.env_step = self.env.captured_step() if graphed else self.env.step
        self.eval_step = self.eval_env.captured_step() if graphed else self.eval_env.step
        self.actor_obs, self.critic_obs = self.env.observe()
        actor_size, critic_size = self.actor_obs.shape[1], self.critic_obs.shape[1]
        action_size = self.env.action_size
        for name, data in (("expert", expert), ("recovery", recovery)):
            # a task config may change what the actor observes (the tasks' actor_sees_*_velocity)
            if data is not None and data["actor_obs"].shape[1] != actor_size:
                raise DatasetError(
                    f"the {name} dataset's actor observations have {data['actor_obs'].shape[1]} values where this "
                    f"task config's have {actor_size}: collect it with the preset that trains on it"
                )
        sizes = transition_sizes(actor_size, critic_size, action_size)
        self.window = NStepWindow(config.n_step, config.gamma)
        self.buffer = ReplayBuffer(config.buffer_size, sizes, self.device)

        def teacher_buffer(data: dict[str, torch.Tensor]) -> ExpertBuffer:
            replay = nstep_dataset(data, config.n_step, config.gamma, with_return_to_go=config.expert_return_floor)
            return ExpertBuffer(replay, self.device)

        self.expert = teacher_buffer(expert) if expert is not None and config.expert_mixing else None
        self.recovery = teacher_buffer(recovery) if recovery is not None else None
        self.replay = MixedReplay(self.buffer, self.expert, config, self.recovery)
        critic_input_size = critic_size if config.asymmetric else actor_size
        self.agent = TD3Agent(
            config, actor_size, critic_input_size, action_size, self.replay, self.device, seed, graphed, group
        )
        if self.agent.precision != config.precision and group.leader:
            log.warning(
                "training.precision %s: this device (%s) has no native %s matrix instructions; the learner runs in %s",
                config.precision,
                self.device,
                config.precision,
                self.agent.precision,
            )
        self.mixing = self.expert is not None
        for teacher in (self.expert, self.recovery):
            if teacher is not None:
                data, size = teacher.data, teacher.size
                critic_view = self.agent.critic_view(data["actor_obs"], data["critic_obs"])
                self.agent.update_normalizers(data["actor_obs"][:size], critic_view[:size])
        self.env_steps = 0
        self.best: tuple[float, float] | None = None  # (success rate, -mean time) of best.pt
        self.last_metrics: dict[str, torch.Tensor] = {}
        self.phase_ms: dict[str, float] = {}  # one timed step per evaluation interval, see train()
        # How the exploration episodes ended since the last evaluation (success, crash, time
        # limit), counted on the device: when the critic's Q falls below -1 (all the -1
        # reward allows), this tells crashes from a biased critic.
        self.explore_outcomes = torch.zeros(3, dtype=torch.long, device=self.env.device)
        self.stopped_early = False  # the last train() call ended at its wall-clock limit
        self.phased_out_at: int | None = None  # the step at which this process phased the data out
        # While a resume without the buffer refills it: the transitions the buffer held when saved
        self.refill_rows: int | None = None
        self.update_credit = 0.0  # fractional gradient steps carried over while the refill paces them

    # --- the loop -----------------------------------------------------------------------------
    def train(
        self,
        total_env_steps: int,
        progress: bool = True,
        max_wall_s: float | None = None,
        clock_started: float | None = None,
    ) -> dict:
        """Train up to `total_env_steps`; with `max_wall_s`, stop earlier, checkpointed, once that
        many seconds have passed (a resume continues), so a run fits a machine's time slot.
        The clock starts at `clock_started` (a `time.perf_counter()` reading: where the
        command began), else, on a trainer's first call, at its construction, so building
        the worlds and buffers counts against the limit; later calls start it themselves.
        A limit already spent when the loop would begin stops it before the first step.
        `progress` draws a bar over environment steps on stderr (rank 0); what the page and
        scripts read is `metrics.jsonl`, one line per evaluation."""
        config = self.config
        self.out.mkdir(parents=True, exist_ok=True)
        started = time.perf_counter()
        if clock_started is None:
            clock_started = self._set_up_started if self._set_up_started is not None else started
        self._set_up_started = None
        steps_at_start, updates_at_start = self.env_steps, self.agent.updates
        metrics_path = self.out / "metrics.jsonl"
        self.stopped_early = False
        bar = tqdm(
            total=total_env_steps, initial=self.env_steps, unit="step",
            disable=not (progress and self.group.leader), file=sys.stderr, dynamic_ncols=True,
        )  # fmt: skip
        curves = TrainingCurves(self.out, enabled=self.group.leader)
        with bar, closing(curves):
            if self.env_steps < total_env_steps and self._out_of_time(clock_started, max_wall_s):
                self.stopped_early = True  # set-up took the whole limit: not one step
                if self.group.leader:
                    self.save(self.out / "checkpoint.pt")  # a run folder always holds a checkpoint
                    log.warning(
                        "set-up took %.0f s of the %.0f s limit (max_wall_s): no step was taken; "
                        "a rerun with the same limit would take none either",
                        time.perf_counter() - clock_started,
                        max_wall_s,
                    )
            while self.env_steps < total_env_steps and not self.stopped_early:
                # The step after each evaluation is timed, phase by phase, with device syncs
                # (timing every step would stall a GPU run); its numbers go in the next row.
                timed = self.env_steps % config.eval_interval == 0
                clock = [synced_clock(self.device)] if timed else []
                self.explore()
                clock += [synced_clock(self.device)] if timed else []
                if self.buffer.size >= max(1, config.learning_starts * config.num_envs):  # a resume may refill it
                    with update_threads(self.device, config.cpu_update_threads):
                        for _ in range(self.take_gradient_steps()):
                            self.last_metrics = self.agent.update(self.mixing)
                if timed:
                    clock.append(synced_clock(self.device))
                    self.phase_ms = {
                        "explore_ms": 1000 * (clock[1] - clock[0]),
                        "updates_ms": 1000 * (clock[2] - clock[1]),
                    }
                if self.env_steps % config.eval_interval == 0 or self.env_steps == total_env_steps:
                    evaluation_started = time.perf_counter()
                    record = self._evaluate_and_log(started, steps_at_start, updates_at_start)
                    record["evaluation_s"] = time.perf_counter() - evaluation_started
                    if self.group.leader:
                        append_record(metrics_path, record)
                        curves.add(record)
                        self._keep_if_best(record)
                        log.info(_evaluation_line(record))
                        if log.isEnabledFor(logging.DEBUG):  # `-v`: built only when shown
                            log.debug(_timing_line(record))
                    time_s = record["completion_time_mean_s"]
                    bar.set_postfix(
                        success=f"{record['success_rate']:.0%}",
                        time=f"{time_s:.2f}s" if time_s is not None else "-",
                        expert=f"{record['expert_fraction']:.2f}",
                    )
                bar.update(1)
                out_of_time = self._out_of_time(clock_started, max_wall_s)
                checkpoint_due = self.env_steps % config.checkpoint_interval == 0 or self.env_steps == total_env_steps
                if (checkpoint_due or out_of_time) and self.group.leader:
                    self.save(self.out / "checkpoint.pt")
                if out_of_time and self.env_steps < total_env_steps:
                    self.stopped_early = True
                    break
        # Told once the bar is gone, so the lines do not tear it.
        if self.phased_out_at is not None and self.phased_out_at > steps_at_start and self.group.leader:
            log.info("expert data phased out at step %d", self.phased_out_at)
        if self.stopped_early and self.group.leader:
            log.info("stopped at step %d/%d: wall-clock limit %.0f s", self.env_steps, total_env_steps, max_wall_s)
        return self.metrics()

    def take_gradient_steps(self) -> int:
        """How many updates this environment step runs; called once per step, since it spends
        the fractions it carries. `gradient_steps`, or while a resume without the buffer
        refills it (`refill_paced_updates`), that many times the share refilled, at least
        one: at the full rate from the start, the first thousand updates would fit a few
        thousand fresh transitions over and over. Every data-parallel rank adds the same
        rows a step, so all take the same number."""
        full = self.config.gradient_steps
        if self.refill_rows is None:
            return full
        share = self.buffer.size / self.refill_rows
        if share >= 1.0:
            self.refill_rows = None
            return full
        self.update_credit += max(1.0, full * share)
        steps = int(self.update_credit)
        self.update_credit -= steps
        return steps

    def _out_of_time(self, clock_started: float, max_wall_s: float | None) -> bool:
        """Whether `max_wall_s` has passed since `clock_started`; rank 0's clock decides for every rank."""
        if max_wall_s is None:
            return False
        return bool(self.group.broadcast_value(time.perf_counter() - clock_started >= max_wall_s, self.device))

    @torch.no_grad()
    def explore(self) -> None:
        """One step of every environment with exploration noise; stores the transitions."""
        action = self.agent.explore(self.actor_obs, self.critic_obs)
        result = self.env_step(action.to(self.env.device))
        transition = self.window.push(
            {
                "actor_obs": self.actor_obs,
                "critic_obs": self.critic_obs,
                "action": action,
                "reward": result.reward,
                "next_actor_obs": result.actor_obs,
                "next_critic_obs": result.critic_obs,
                "terminated": result.terminated.float(),
                "ended": (result.terminated | result.truncated).float(),
            }
        )
        if transition is not None:
            self.buffer.add(transition)
        self.actor_obs, self.critic_obs = result.actor_obs, result.critic_obs
        ended = result.terminated | result.truncated
        outcomes = (ended & result.success, ended & result.crashed, result.truncated & ~result.terminated)
        self.explore_outcomes += torch.stack([outcome.sum() for outcome in outcomes])
        finished = torch.nonzero(ended).flatten()
        if finished.numel():
            actor_obs, critic_obs = self.env.reset(finished)
            self.actor_obs = torch.where(ended[:, None], actor_obs, self.actor_obs)
            self.critic_obs = torch.where(ended[:, None], critic_obs, self.critic_obs)
        self.env_steps += 1

    def metrics(self) -> dict[str, float]:
        return {name: float(value) for name, value in self.last_metrics.items()}

    def _evaluate_and_log(self, started: float, steps_at_start: int, updates_at_start: int) -> dict:
        """Rank 0 evaluates; every rank takes its success rate for the phase-out decision."""
        if self.group.leader:
            evaluation = evaluate(self.eval_env, self.agent.actor, self.config.eval_episodes, self.eval_step)
        else:
            evaluation = Evaluation(0.0, None, None, 0)
        success_rate = self.group.broadcast_value(evaluation.success_rate, self.device)
        threshold = self.config.phase_out_threshold
        if self.mixing and threshold is not None and success_rate >= threshold:
            self.mixing = False  # phase the expert data out, for good
            self.phased_out_at = self.env_steps
        elapsed = max(time.perf_counter() - started, 1e-9)
        succeeded, crashed, timed_out = self.explore_outcomes.tolist()
        self.explore_outcomes.zero_()
        ended = max(succeeded + crashed + timed_out, 1)
        new_transitions = (self.env_steps - steps_at_start) * self.config.num_envs * self.group.world_size
        return {
            "env_steps": self.env_steps,
            "transitions": self.env_steps * self.config.num_envs * self.group.world_size,
            "updates": self.agent.updates,
            "success_rate": evaluation.success_rate,
            "completion_time_mean_s": evaluation.completion_time_mean_s,
            "completion_time_std_s": evaluation.completion_time_std_s,
            "crash_rate": evaluation.crash_rate,
            "explore_episodes": succeeded + crashed + timed_out,
            "explore_success_share": succeeded / ended,
            "explore_crash_share": crashed / ended,
            "explore_timeout_share": timed_out / ended,
            "expert_fraction": self.config.expert_fraction if self.mixing else 0.0,
            "precision": self.agent.precision,  # as run on this device (rl.precision)
            "env_steps_per_s": new_transitions / elapsed,
            "learners": self.group.world_size,
            "gradient_steps_per_s": (self.agent.updates - updates_at_start) / elapsed,
            "wall_s": elapsed,
            **self.phase_ms,
            **self.metrics(),
        }

    # --- checkpoints --------------------------------------------------------------------------
    def _keep_if_best(self, record: dict) -> None:
        """Training curves of sparse-reward TD3 wander (a later policy can be slower than an
        earlier one), so the best evaluation so far is kept as `best.pt`: highest success
        rate, then shortest mean completion time. Its numbers come from the training-time
        evaluation episodes; `eval` on it with another seed gives the unbiased ones."""
        time_s = record["completion_time_mean_s"]
        score = (record["success_rate"], -time_s if time_s is not None else float("-inf"))
        if self.best is None or score > self.best:
            self.best = score
            self.save(self.out / "best.pt", with_buffer=False)

    def save(self, path: Path, with_buffer: bool = True) -> None:
        """The agent's `state_dict()` and the trainer's own state, in one flat dictionary
        (`rl.run.load_actor` reads `config` and `actor` from it)."""
        # Data-parallel ranks each hold their own shard: none is saved, a resume refills them.
        keep_buffer = with_buffer and self.config.checkpoint_buffer and not self.group.active
        state = {
            "config": self.config.model_dump(mode="json"),
            "task": self.env.task.name,
            "task_config": self.env.task.config.model_dump(mode="json"),
            **self.agent.state_dict(),
            "env_steps": self.env_steps,
            "mixing": self.mixing,
            "buffer": self.buffer.state_dict() if keep_buffer else None,
            "buffer_rows": self.buffer.size,  # what a resume without the buffer refills to
            "best": self.best,
            "provenance": self.provenance,
        }
        replace_atomic(path, lambda scratch: torch.save(state, scratch))

    def load(self, path: Path) -> None:
        state = torch.load(path, map_location=self.device, weights_only=False)
        self.agent.load_state_dict(state)
        self.env_steps = state["env_steps"]
        if state["mixing"] and self.expert is None:
            raise ValueError(
                f"{path} was still mixing expert data in at step {self.env_steps}: resume it with its --dataset "
                "(training on without it would change the algorithm mid-run)"
            )
        saved = state["config"].get("recovery_fraction", 0.0)
        if saved != self.config.recovery_fraction:
            raise ValueError(
                f"{path} was trained with recovery_fraction={saved}, not {self.config.recovery_fraction}: resume it "
                "with its own settings (changing where the recovery data goes would change the algorithm mid-run)"
            )
        self.mixing = state["mixing"]
        self.best = tuple(state["best"]) if state.get("best") is not None else None
        if state["buffer"] is not None:
            self.buffer.load_state_dict(state["buffer"])
        elif self.config.refill_paced_updates:
            self._pace_the_refill(state)

    def _pace_the_refill(self, state: dict) -> None:
        """Refill to what the saved buffer held (a checkpoint written before that was
        recorded: its buffer size or every transition it had stepped, the fewer), at most
        this buffer's capacity."""
        saved = state["config"]
        held = state.get("buffer_rows")
        if held is None:
            held = min(saved["buffer_size"], self.env_steps * saved["num_envs"])
        rows = min(self.buffer.capacity, held)
        if rows == 0:
            return
        self.refill_rows, self.update_credit = rows, 0.0
        if self.group.leader:
            log.info(
                "resumed at step %d without the replay buffer: updates grow from 1 to %d per step as it refills "
                "to the %d transitions it held (refill_paced_updates)",
                self.env_steps,
                self.config.gradient_steps,
                rows,
            )


def _evaluation_line(record: dict) -> str:
    """One evaluation, as `train` tells it (the bar's postfix keeps only the latest)."""
    time_s, q_mean = record["completion_time_mean_s"], record.get("q_mean")
    return (
        f"step {record['env_steps']}: success {record['success_rate']:.0%}"
        f"{f', {time_s:.2f} s' if time_s is not None else ''}, crashes {record['crash_rate']:.0%}, "
        f"expert share {record['expert_fraction']:.2f}{f', Q {q_mean:.3f}' if q_mean is not None else ''}"
    )


def _timing_line(record: dict) -> str:
    """Where the evaluated step's time went, and the losses: what `-v` adds."""
    losses = ", ".join(f"{key} {record[key]:.4g}" for key in ("critic_loss", "actor_loss") if key in record)
    return (
        f"step {record['env_steps']}: explore {record.get('explore_ms', 0.0):.1f} ms, updates "
        f"{record.get('updates_ms', 0.0):.1f} ms, evaluation {record['evaluation_s']:.2f} s, "
        f"{record['gradient_steps_per_s']:.0f} gradient steps/s{', ' + losses if losses else ''}"
    )


@contextmanager
def update_threads(device: torch.device | str, threads: int) -> Iterator[None]:
    """On a CPU, the updates use `threads` torch threads, then torch goes back to what it
    had. The CLI keeps torch at one thread because its pool would spin on the cores
    MuJoCo steps the worlds on (`workbench.cli.main`); while the learner updates, the
    simulator is idle, so an idle machine updates faster on all its cores (`bench
    learner`). On cores another process also uses, torch's threads wait for each other at
    every op and two trainings side by side slow to a crawl (docs/BENCHMARKS.md), so more
    than one is asked for, never the default."""
    if torch.device(device).type != "cpu" or threads == torch.get_num_threads():
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)
