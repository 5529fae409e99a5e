"""The TD3 agent: actor, bounded twin critic, their targets and optimisers, and the update.

The update is TD3's with the paper's switches (`rl.config`): n-step targets that only
termination stops (a time limit still bootstraps), clipped double-Q or the twins' mean,
target policy smoothing, a delayed actor step with action regularisation, Polyak
targets, a critic bounded inside the sparse reward's returns, an asymmetric critic, and
optionally the expert return floor. Batches come from a `MixedReplay` that the trainer
fills; whether expert data is mixed in is the trainer's decision, passed to every
update. The agent knows no environment, file or log: `rl.trainer` owns those, and a
checkpoint holds `state_dict()` beside the trainer's own state.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F

from rl.buffer import MixedReplay
from rl.config import TD3Config
from rl.distributed import SINGLE, Group
from rl.graphed import CapturedUpdates
from rl.networks import Actor, Critic
from rl.precision import effective_precision, learner_precision

# What `state_dict()` holds besides `updates` and `generator`: the checkpoint's keys.
MODULES = ("actor", "critic", "actor_target", "critic_target", "actor_optimizer", "critic_optimizer")


class TD3Agent:
    def __init__(
        self,
        config: TD3Config,
        actor_size: int,
        critic_size: int,
        action_size: int,
        replay: MixedReplay,
        device: torch.device,
        seed: int,
        cuda_graph: bool = False,
        group: Group = SINGLE,
    ) -> None:
        """`critic_size`: the critic's observation width (the actor's where the critic is
        not asymmetric). `seed` seeds the generator of batches and exploration noise, on
        `device`, so a GPU update never waits for a host-to-device copy. `cuda_graph`:
        replay updates as captured graphs (`rl.graphed`; the caller decides, as its
        environment steps are captured too). Under data parallelism, `group` makes every
        rank start from rank 0's networks, gathers the normalisers' statistics and
        averages gradients."""
        self.config = config
        self.precision = effective_precision(config.precision, device)  # bf16 only where native
        self.replay = replay
        self.device = device
        self.group = group
        self.generator = torch.Generator(device=device).manual_seed(seed)
        q_min = -2.0 * config.reward_scale / (1.0 - config.gamma) if config.bounded_critic else None
        self.actor = Actor(actor_size, action_size, config.actor_hidden).to(device)
        self.critic = Critic(critic_size, action_size, config.critic_hidden, q_min, config.reward_scale).to(device)
        group.broadcast_module(self.actor)
        group.broadcast_module(self.critic)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        # one fused kernel per step, on the CPU too (its per-tensor loop is slower)
        adam = {"fused": True, "capturable": cuda_graph} if device.type == "cuda" else {"fused": True}
        self.actor_parameters = list(self.actor.parameters())
        self.actor_optimizer = torch.optim.Adam(self.actor_parameters, lr=config.actor_lr, **adam)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr, **adam)
        self.noise_std = torch.linspace(
            config.exploration_noise_min, config.exploration_noise_max, config.num_envs, device=device
        )[:, None]  # one exploration noise level per environment
        self.updates = 0
        self.captured = CapturedUpdates(self) if cuda_graph else None

    # --- acting -----------------------------------------------------------------------------
    def critic_view(self, actor_obs: torch.Tensor, critic_obs: torch.Tensor) -> torch.Tensor:
        """What the critic sees: the exact observation where it is asymmetric, else the actor's."""
        return critic_obs if self.config.asymmetric else actor_obs

    def _critic_input(self, batch: dict[str, torch.Tensor], key: str) -> torch.Tensor:
        return self.critic_view(batch[key.replace("critic", "actor")], batch[key])

    @torch.no_grad()
    def update_normalizers(self, actor_obs: torch.Tensor, critic_obs: torch.Tensor) -> None:
        """Fold observations into the actor's and critic's running statistics (`critic_obs`
        as `critic_view` gives it)."""
        self.actor.normalizer.update(actor_obs)
        self.critic.normalizer.update(critic_obs)

    @torch.no_grad()
    def explore(self, actor_obs: torch.Tensor, critic_obs: torch.Tensor) -> torch.Tensor:
        """The actions of one exploration step, one row per environment: the actor's plus
        each environment's Gaussian noise, clipped to [-1, 1]. Every rank's observations
        update the normalisers first, so they stay identical across learners."""
        observation = actor_obs.to(self.device)
        critic_observation = self.critic_view(actor_obs, critic_obs).to(self.device)
        self.update_normalizers(self.group.gather_rows(observation), self.group.gather_rows(critic_observation))
        action = self.actor(observation)
        noise = torch.randn(action.shape, generator=self.generator, device=self.device) * self.noise_std
        return (action + noise).clamp(-1.0, 1.0)

    # --- learning -----------------------------------------------------------------------------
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

    def update(self, mixing: bool) -> dict[str, torch.Tensor]:
        """One critic update (and every `policy_delay`-th an actor update), on a batch with
        expert data mixed in while `mixing`; the metrics stay on the device, so the loop
        does not wait for the GPU after every update."""
        self.updates += 1
        actor_step = self.updates % self.config.policy_delay == 0
        if self.captured is not None:
            return self.captured.run(mixing, actor_step)
        return self.update_step(mixing, actor_step)

    def update_step(self, mixing: bool, actor_step: bool, in_graph: bool = False) -> dict[str, torch.Tensor]:
        """The update itself, with everything that varies between updates given as
        arguments, so that each combination can be captured once as a graph."""
        with learner_precision(self.precision, self.device, cache=not in_graph):
            return self._update(mixing, actor_step, in_graph)

    def _update(self, mixing: bool, actor_step: bool, in_graph: bool) -> dict[str, torch.Tensor]:
        config = self.config
        batch = self.replay.sample_in_graph(mixing) if in_graph else self.replay.sample(mixing, self.generator)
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
            regularization = config.action_regularization * (action**2).mean()
            actor_loss = -self.critic.first(critic_obs, action).mean() + regularization
            self.actor_optimizer.zero_grad(set_to_none=True)
            # the actor's gradients alone: the critic's weight gradients would be thrown away
            actor_loss.backward(inputs=self.actor_parameters)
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

    # --- state --------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Networks, optimisers, the update count (it times the delayed actor step) and the
        generator's state: everything a resumed update continues from."""
        return {
            **{name: getattr(self, name).state_dict() for name in MODULES},
            "updates": self.updates,
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        """`state` as `state_dict()` gave it, or a whole checkpoint (other keys are ignored)."""
        for name in MODULES:
            getattr(self, name).load_state_dict(state[name])
        self.updates = state["updates"]
        self.generator.set_state(state["generator"].cpu())  # a map_location may have moved it
