"""Offline-to-online TD3 on the sparse task reward, in one readable loop (FastTD3 style).

Many environments step together; every environment step adds one transition per world
to the online buffer and runs `gradient_steps` updates. While expert mixing is on, a
share `expert_fraction` of every batch comes from the SMPC dataset; it is switched off
for good the first time the evaluated success rate reaches `phase_out_threshold`.
Under torchrun each rank is one data-parallel learner (`rl.distributed`): its own
environments and buffer, gradients averaged, rank 0 evaluating and checkpointing.
Only termination (success or crash) stops the bootstrap; a time-limit truncation
bootstraps from the true next observation, which the environment hands over before it
resets the world.
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F

from rl.buffer import ExpertBuffer, ReplayBuffer
from rl.config import TD3Config
from rl.distributed import SINGLE, Group
from rl.episodes import EpisodeLog
from rl.graphed import CapturedUpdates
from rl.networks import Actor, Critic
from rl.nstep import NStepWindow, nstep_dataset
from rl.precision import learner_precision
from tasks.base import Task
from tasks.env import Env, StepResult
from tasks.files import replace_atomic
from tasks.robots.base import CONTROL_DT
from tasks.sim import Backend

_FINISHED_CHECK_STEPS = 25


@dataclass(frozen=True)
class Evaluation:
    success_rate: float
    completion_time_mean_s: float | None
    completion_time_std_s: float | None
    episodes: int
    completion_times_s: tuple[float, ...] = ()  # of the successful episodes
    crash_rate: float = 0.0


def evaluate(
    env: Env,
    actor: Actor,
    episodes: int,
    env_step: Callable[[torch.Tensor], StepResult] | None = None,
    log: EpisodeLog | None = None,
) -> Evaluation:
    """Run `episodes` episodes without exploration noise (batches of env.nworld), stepping
    with `env_step` (default `env.step`; a trainer passes its captured one), and, given a
    `log`, keep a record of every episode in it.

    Outcomes stay on the device until a batch ends: on a GPU, asking after every step
    whether a world has finished stalls the run at each step (a 64-world evaluation of a
    20 s task is 1000 of them), so there it asks every `_FINISHED_CHECK_STEPS`. On the CPU
    asking is free, and it asks every step, as the runs in docs/ were measured."""
    successes, crashes, times, done_total = 0, 0, [], 0
    device = next(actor.parameters()).device
    check_every = 1 if env.device.type == "cpu" else _FINISHED_CHECK_STEPS
    env_step = env_step or env.step
    worlds = torch.arange(env.nworld, device=env.device)
    while done_total < episodes:
        batch = min(env.nworld, episodes - done_total)
        actor_obs, _ = env.reset()
        running = worlds < batch
        ended_at = torch.zeros(env.nworld, dtype=torch.long, device=env.device)  # steps at the end
        won = torch.zeros(env.nworld, dtype=torch.bool, device=env.device)
        crashed = torch.zeros(env.nworld, dtype=torch.bool, device=env.device)
        if log is not None:
            log.begin(env)
        for step in range(env.task.config.max_steps):
            with torch.no_grad():
                action = actor(actor_obs.to(device)).to(env.device)
            result = env_step(action)
            if log is not None:
                log.step(env, result, running)
            ended = (result.terminated | result.truncated) & running
            ended_at = torch.where(ended, env.steps, ended_at)
            won |= ended & result.success
            crashed |= ended & result.crashed
            running &= ~ended
            actor_obs = result.actor_obs
            if (step + 1) % check_every == 0 and not running.any():
                break
        if log is not None:
            log.end(batch, ended_at, won, crashed)
        order = torch.argsort(ended_at[won] * env.nworld + worlds[won])  # in the order they finished
        successes += int(won.sum())
        crashes += int(crashed.sum())
        times += (ended_at[won][order].float() * CONTROL_DT).tolist()
        done_total += batch
    mean = sum(times) / len(times) if times else None
    std = (sum((t - mean) ** 2 for t in times) / len(times)) ** 0.5 if times else None
    return Evaluation(successes / episodes, mean, std, episodes, tuple(times), crashes / episodes)


def synced_clock(device: torch.device) -> float:
    """The time once `device` has finished what was queued on it (GPU work is asynchronous)."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter()


class TD3:
    def __init__(
        self,
        task: Task,
        config: TD3Config,
        out: Path,
        expert: dict[str, torch.Tensor] | None = None,
        backend: Backend = "mujoco",
        seed: int = 0,
        device: str | None = None,
        group: Group = SINGLE,
    ) -> None:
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
        seed += 1009 * group.rank  # each rank its own environments and batches
        # On the learner's device: batches and exploration noise are drawn there, so a GPU
        # update never waits for a host-to-device copy (a CPU run draws exactly as before).
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        sim_device = str(self.device) if backend == "warp" and self.device.type == "cuda" else None
        self.env = Env(task, backend, nworld=config.num_envs, seed=seed, device=sim_device)
        if config.random_episode_start:
            # as rsl_rl's init_at_random_ep_len: a time limit bootstraps, so an episode cut
            # short costs nothing, and the replay stops holding every world at the same phase
            elapsed = torch.randint(
                0, task.config.max_steps, (config.num_envs,), generator=torch.Generator().manual_seed(seed)
            )
            self.env.steps.copy_(elapsed)
        # evaluation worlds: at most 64, or a quarter of the exploration worlds where there
        # are more (a GPU run evaluates 256 episodes in one batch for the time of 64)
        eval_worlds = min(config.eval_episodes, max(64, config.num_envs // 4))
        self.eval_env = Env(task, backend, nworld=eval_worlds, seed=seed + 7, model=self.env.model, device=sim_device)
        cuda = self.device.type == "cuda"
        graphed = cuda and config.cuda_graph and not group.active
        # With cuda_graph, environment steps are replayed graphs too (where the simulator is on CUDA)
        self.env_step = self.env.captured_step() if graphed else self.env.step
        self.eval_step = self.eval_env.captured_step() if graphed else self.eval_env.step
        actor_obs, critic_obs = self.env.observe()
        self.actor_obs, self.critic_obs = actor_obs, critic_obs
        actor_size = actor_obs.shape[1]
        critic_size = critic_obs.shape[1] if config.asymmetric else actor_size
        action_size = self.env.action_size
        q_min = -2.0 * config.reward_scale / (1.0 - config.gamma) if config.bounded_critic else None
        self.actor = Actor(actor_size, action_size, config.actor_hidden).to(self.device)
        self.critic = Critic(critic_size, action_size, config.critic_hidden, q_min, config.reward_scale).to(self.device)
        group.broadcast_module(self.actor)
        group.broadcast_module(self.critic)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        adam = {"fused": True, "capturable": graphed} if cuda else {}  # one kernel per step on CUDA
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr, **adam)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr, **adam)
        sizes = {
            "actor_obs": actor_size, "critic_obs": critic_obs.shape[1], "action": action_size, "reward": 0,
            "next_actor_obs": actor_size, "next_critic_obs": critic_obs.shape[1], "terminated": 0, "discount": 0,
        }  # fmt: skip
        self.window = NStepWindow(config.n_step, config.gamma)
        self.buffer = ReplayBuffer(config.buffer_size, sizes, self.device)
        if expert is not None and config.expert_mixing:
            replay = nstep_dataset(expert, config.n_step, config.gamma, with_return_to_go=config.expert_return_floor)
            self.expert = ExpertBuffer(replay, self.device)
        else:
            self.expert = None
        self.mixing = self.expert is not None
        if self.expert is not None:
            self.actor.normalizer.update(self.expert.data["actor_obs"][: self.expert.size])
            self.critic.normalizer.update(self._critic_input(self.expert.data, "critic_obs")[: self.expert.size])
        self.noise_std = torch.linspace(
            config.exploration_noise_min, config.exploration_noise_max, config.num_envs, device=self.device
        )[:, None]
        self.env_steps = 0
        self.updates = 0
        self.best: tuple[float, float] | None = None  # (success rate, -mean time) of best.pt
        self.last_metrics: dict[str, torch.Tensor] = {}
        self.phase_ms: dict[str, float] = {}  # one timed step per evaluation interval, see train()
        # How the exploration episodes ended since the last evaluation (success, crash, time
        # limit), counted on the device: when the critic's Q falls below -1 (all the -1
        # reward allows), this tells crashes from a biased critic.
        self.explore_outcomes = torch.zeros(3, dtype=torch.long, device=self.env.device)
        self.captured = CapturedUpdates(self) if graphed else None
        self.stopped_early = False  # the last train() call ended at its wall-clock limit

    # --- acting -----------------------------------------------------------------------------
    def _critic_input(self, batch: dict[str, torch.Tensor], key: str) -> torch.Tensor:
        if self.config.asymmetric:
            return batch[key]
        return batch[key.replace("critic", "actor")]

    @torch.no_grad()
    def explore(self) -> None:
        """One step of every environment with exploration noise; stores the transitions."""
        observation = self.actor_obs.to(self.device)
        critic_observation = self._critic_input(
            {"critic_obs": self.critic_obs, "actor_obs": self.actor_obs}, "critic_obs"
        )
        self.actor.normalizer.update(self.group.gather_rows(observation))
        self.critic.normalizer.update(self.group.gather_rows(critic_observation.to(self.device)))
        action = self.actor(observation)
        noise = torch.randn(action.shape, generator=self.generator, device=self.device) * self.noise_std
        action = (action + noise).clamp(-1.0, 1.0)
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

    # --- learning -----------------------------------------------------------------------------
    def batch(self, mixing: bool, in_graph: bool = False) -> dict[str, torch.Tensor]:
        """`in_graph`: drawn as a captured graph must draw (see ReplayBuffer.sample_in_graph)."""
        size = self.config.batch_size
        expert_size = round(size * self.config.expert_fraction) if mixing else 0
        sources = [(self.buffer, size - expert_size), (self.expert, expert_size)]
        parts = [
            source.sample_in_graph(n) if in_graph else source.sample(n, self.generator)
            for source, n in sources
            if n > 0
        ]
        if self.config.expert_return_floor and size - expert_size > 0:  # online returns are not known
            parts[0]["return_to_go"] = torch.full_like(parts[0]["reward"], -torch.inf)
        return parts[0] if len(parts) == 1 else {key: torch.cat([part[key] for part in parts]) for key in parts[0]}

    @torch.no_grad()
    def td_target(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """R c + gamma^k (1 - terminated) min Q'(s', pi'(s') + smoothing), with R the (n-step)
        reward sum: a truncated transition (time limit) still bootstraps; only success or a
        crash ends the return. Without `clipped_double_q` the mean of the twin Q' replaces
        their minimum; with `expert_return_floor` an expert transition's target is at least
        its episode's realised return (times c)."""
        config = self.config
        noise = (torch.randn_like(batch["action"]) * config.smoothing_noise).clamp(
            -config.smoothing_clip, config.smoothing_clip
        )
        next_action = (self.actor_target(batch["next_actor_obs"]) + noise).clamp(-1.0, 1.0)
        target_q1, target_q2 = self.critic_target(self._critic_input(batch, "next_critic_obs"), next_action)
        reward = config.reward_scale * batch["reward"]
        bootstrap = batch["discount"] * (1.0 - batch["terminated"])
        twin = torch.minimum(target_q1, target_q2) if config.clipped_double_q else 0.5 * (target_q1 + target_q2)
        target = reward + bootstrap * twin
        if "return_to_go" in batch:
            target = torch.maximum(target, config.reward_scale * batch["return_to_go"])
        return target

    def update(self) -> dict[str, torch.Tensor]:
        """One critic update (and every `policy_delay`-th an actor update); the metrics stay
        on the device, so the loop does not wait for the GPU after every update."""
        self.updates += 1
        actor_step = self.updates % self.config.policy_delay == 0
        if self.captured is not None:
            return self.captured.run(self.mixing, actor_step)
        return self.update_step(self.mixing, actor_step)

    def update_step(self, mixing: bool, actor_step: bool, in_graph: bool = False) -> dict[str, torch.Tensor]:
        """The update itself, with everything that varies between updates given as
        arguments, so that each combination can be captured once as a graph."""
        with learner_precision(self.config.precision, self.device, cache=not in_graph):
            return self._update(mixing, actor_step, in_graph)

    def _update(self, mixing: bool, actor_step: bool, in_graph: bool) -> dict[str, torch.Tensor]:
        config = self.config
        batch = self.batch(mixing, in_graph)
        critic_obs = self._critic_input(batch, "critic_obs")
        target = self.td_target(batch)
        q1, q2 = self.critic(critic_obs, batch["action"])
        critic_loss = F.mse_loss(q1, target) + F.mse_loss(q2, target)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.group.average_gradients(self.critic)
        self.critic_optimizer.step()
        q = q1.detach()
        metrics = {"critic_loss": critic_loss.detach(), "q_mean": q.mean(), "q_min": q.min(), "q_max": q.max()}
        if actor_step:
            action = self.actor(batch["actor_obs"])
            actor_loss = -self.critic(critic_obs, action)[0].mean() + config.action_regularization * (action**2).mean()
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.group.average_gradients(self.actor)
            self.actor_optimizer.step()
            metrics["actor_loss"] = actor_loss.detach()
        self._polyak()
        return metrics

    @torch.no_grad()
    def _polyak(self) -> None:
        """All target parameters in one fused lerp: a loop of one small kernel per tensor
        cost a launch each on the GPU, 8 updates per environment step."""
        pairs = ((self.actor, self.actor_target), (self.critic, self.critic_target))
        online = [p for network, _ in pairs for p in network.parameters()]
        target = [p for _, network in pairs for p in network.parameters()]
        torch._foreach_lerp_(target, online, self.config.tau)
        # the normalisers' statistics: copied, not averaged
        torch._foreach_copy_([b for _, n in pairs for b in n.buffers()], [b for n, _ in pairs for b in n.buffers()])

    # --- the loop -----------------------------------------------------------------------------
    def train(self, total_env_steps: int, progress: bool = True, max_wall_s: float | None = None) -> dict:
        """Train up to `total_env_steps`; with `max_wall_s`, stop earlier, checkpointed, once this
        call has run that long (a resume continues), so a run fits a machine's time slot."""
        config = self.config
        self.out.mkdir(parents=True, exist_ok=True)
        started = time.perf_counter()
        steps_at_start, updates_at_start = self.env_steps, self.updates
        metrics_path = self.out / "metrics.jsonl"
        self.stopped_early = False
        while self.env_steps < total_env_steps:
            # The step after each evaluation is timed, phase by phase, with device syncs
            # (timing every step would stall a GPU run); its numbers go in the next row.
            timed = self.env_steps % config.eval_interval == 0
            clock = [synced_clock(self.device)] if timed else []
            self.explore()
            clock += [synced_clock(self.device)] if timed else []
            if self.buffer.size >= max(1, config.learning_starts * config.num_envs):  # a resume may refill it
                for _ in range(config.gradient_steps):
                    self.last_metrics = self.update()
            if timed:
                clock.append(synced_clock(self.device))
                self.phase_ms = {"explore_ms": 1000 * (clock[1] - clock[0]), "updates_ms": 1000 * (clock[2] - clock[1])}
            if self.env_steps % config.eval_interval == 0 or self.env_steps == total_env_steps:
                evaluation_started = time.perf_counter()
                record = self._evaluate_and_log(started, steps_at_start, updates_at_start)
                record["evaluation_s"] = time.perf_counter() - evaluation_started
                if self.group.leader:
                    with metrics_path.open("a") as stream:
                        stream.write(json.dumps(record) + "\n")
                    self._keep_if_best(record)
                if progress and self.group.leader:
                    print(
                        f"step {self.env_steps}/{total_env_steps}: success {record['success_rate']:.0%}, "
                        f"expert {record['expert_fraction']:.2f}, {record['env_steps_per_s']:.0f} env steps/s",
                        flush=True,
                    )
            out_of_time = False
            if max_wall_s is not None:  # rank 0's clock decides for every rank
                out_of_time = bool(self.group.broadcast_value(time.perf_counter() - started >= max_wall_s, self.device))
            checkpoint_due = self.env_steps % config.checkpoint_interval == 0 or self.env_steps == total_env_steps
            if (checkpoint_due or out_of_time) and self.group.leader:
                self.save(self.out / "checkpoint.pt")
            if out_of_time and self.env_steps < total_env_steps:
                self.stopped_early = True
                if self.group.leader:
                    print(f"stopped at step {self.env_steps}/{total_env_steps}: wall-clock limit {max_wall_s:.0f} s")
                break
        return self.metrics()

    def metrics(self) -> dict[str, float]:
        return {name: float(value) for name, value in self.last_metrics.items()}

    def _evaluate_and_log(self, started: float, steps_at_start: int, updates_at_start: int) -> dict:
        """Rank 0 evaluates; every rank takes its success rate for the phase-out decision."""
        if self.group.leader:
            evaluation = evaluate(self.eval_env, self.actor, self.config.eval_episodes, self.eval_step)
        else:
            evaluation = Evaluation(0.0, None, None, 0)
        success_rate = self.group.broadcast_value(evaluation.success_rate, self.device)
        if self.mixing and success_rate >= self.config.phase_out_threshold:
            self.mixing = False  # phase the expert data out, for good
        elapsed = max(time.perf_counter() - started, 1e-9)
        succeeded, crashed, timed_out = self.explore_outcomes.tolist()
        self.explore_outcomes.zero_()
        ended = max(succeeded + crashed + timed_out, 1)
        new_transitions = (self.env_steps - steps_at_start) * self.config.num_envs * self.group.world_size
        return {
            "env_steps": self.env_steps,
            "transitions": self.env_steps * self.config.num_envs * self.group.world_size,
            "updates": self.updates,
            "success_rate": evaluation.success_rate,
            "completion_time_mean_s": evaluation.completion_time_mean_s,
            "completion_time_std_s": evaluation.completion_time_std_s,
            "crash_rate": evaluation.crash_rate,
            "explore_episodes": succeeded + crashed + timed_out,
            "explore_success_share": succeeded / ended,
            "explore_crash_share": crashed / ended,
            "explore_timeout_share": timed_out / ended,
            "expert_fraction": self.config.expert_fraction if self.mixing else 0.0,
            "env_steps_per_s": new_transitions / elapsed,
            "learners": self.group.world_size,
            "gradient_steps_per_s": (self.updates - updates_at_start) / elapsed,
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
        # Data-parallel ranks each hold their own shard: none is saved, a resume refills them.
        keep_buffer = with_buffer and self.config.checkpoint_buffer and not self.group.active
        state = {
            "config": self.config.model_dump(mode="json"),
            "task": self.env.task.name,
            "task_config": self.env.task.config.model_dump(mode="json"),
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "env_steps": self.env_steps,
            "updates": self.updates,
            "mixing": self.mixing,
            "buffer": self.buffer.state_dict() if keep_buffer else None,
            "best": self.best,
            "generator": self.generator.get_state(),
        }
        replace_atomic(path, lambda scratch: torch.save(state, scratch))

    def load(self, path: Path) -> None:
        state = torch.load(path, map_location=self.device, weights_only=False)
        for name in ("actor", "critic", "actor_target", "critic_target", "actor_optimizer", "critic_optimizer"):
            getattr(self, name).load_state_dict(state[name])
        self.env_steps, self.updates, self.mixing = state["env_steps"], state["updates"], state["mixing"]
        self.mixing = self.mixing and self.expert is not None
        self.best = tuple(state["best"]) if state.get("best") is not None else None
        if state["buffer"] is not None:
            self.buffer.load_state_dict(state["buffer"])
        self.generator.set_state(state["generator"].cpu())  # map_location moved it to the device
