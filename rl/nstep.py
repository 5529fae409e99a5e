"""n-step returns, for online transitions (a rolling window per environment) and for the
expert dataset (episodes stored contiguously, in step order).

An n-step transition from s_t sums gamma^i r_{t+i} until the episode ends or n steps
pass, and bootstraps from the observation after its last step with weight gamma^k
(k = steps summed), or not at all if that step terminated. n = 1 is plain TD3, the
paper's setting; larger n propagates the sparse reward faster per update.

Each expert transition also carries its episode's discounted return from that step on
(`return_to_go`), the value the teacher actually realised: a lower bound the learner can
hold its target to (TD3Config.expert_return_floor).
"""

from __future__ import annotations

import torch

OUTPUT = ("actor_obs", "critic_obs", "action", "reward", "next_actor_obs", "next_critic_obs", "terminated", "discount")


def _combine(window: dict[str, torch.Tensor], gamma: float) -> dict[str, torch.Tensor]:
    """window: name -> (n, B, ...) consecutive steps; returns the n-step transition of step 0."""
    ended = window["ended"].bool()  # (n, B)
    n = ended.shape[0]
    ended_before = (torch.cumsum(ended.int(), dim=0) - ended.int()) > 0
    alive = ~ended_before
    powers = gamma ** torch.arange(n, dtype=torch.float32, device=ended.device)[:, None]
    reward = (alive * powers * window["reward"]).sum(dim=0)
    last = torch.where(
        ended.any(dim=0), torch.argmax(ended.int(), dim=0), torch.full_like(ended[0], n - 1, dtype=torch.long)
    )
    columns = torch.arange(ended.shape[1], device=ended.device)
    out = {name: window[name][0] for name in ("actor_obs", "critic_obs", "action")}
    out["reward"] = reward
    out["next_actor_obs"] = window["next_actor_obs"][last, columns]
    out["next_critic_obs"] = window["next_critic_obs"][last, columns]
    out["terminated"] = window["terminated"][last, columns].float()
    out["discount"] = gamma ** (last.float() + 1.0)
    return out


class NStepWindow:
    """Holds the last n steps of every environment; emits one n-step transition per step."""

    def __init__(self, n: int, gamma: float) -> None:
        self.n = n
        self.gamma = gamma
        self.steps: list[dict[str, torch.Tensor]] = []

    def push(self, step: dict[str, torch.Tensor]) -> dict[str, torch.Tensor] | None:
        self.steps.append(step)
        if len(self.steps) < self.n:
            return None
        window = {name: torch.stack([s[name] for s in self.steps]) for name in step}
        self.steps.pop(0)
        return _combine(window, self.gamma)


def nstep_dataset(
    data: dict[str, torch.Tensor], n: int, gamma: float, with_return_to_go: bool = False
) -> dict[str, torch.Tensor]:
    """n-step transitions of a dataset sorted by (episode_id, step), with each one's
    `return_to_go` if asked for."""
    order = torch.argsort(data["episode_id"] * (1 << 20) + data["step"].long())
    data = {name: value[order] for name, value in data.items()}
    count = len(data["reward"])
    episode = data["episode_id"]
    shifted: dict[str, list[torch.Tensor]] = {
        name: [] for name in ("reward", "next_actor_obs", "next_critic_obs", "terminated", "ended")
    }
    for i in range(n):
        index = torch.clamp(torch.arange(count) + i, max=count - 1)
        same = episode[index] == episode
        ended = (data["terminated"] | data["truncated"]).float()
        shifted["reward"].append(torch.where(same, data["reward"][index], torch.zeros_like(data["reward"])))
        shifted["next_actor_obs"].append(data["next_actor_obs"][index])
        shifted["next_critic_obs"].append(data["next_critic_obs"][index])
        shifted["terminated"].append(data["terminated"][index].float())
        # leaving the episode counts as its end (the last stored step always ends it)
        shifted["ended"].append(torch.where(same, ended[index], torch.ones_like(ended)))
    window = {name: torch.stack(values) for name, values in shifted.items()}
    for name in ("actor_obs", "critic_obs", "action"):
        window[name] = data[name][None].expand(n, *data[name].shape)
    out = _combine(window, gamma)
    if with_return_to_go:
        out["return_to_go"] = returns_to_go(data, gamma)
    return out


def returns_to_go(data: dict[str, torch.Tensor], gamma: float) -> torch.Tensor:
    """sum_i gamma^i r_{t+i} to the end of each episode, for data sorted by (episode, step).

    Only an episode whose last stored step terminated (success or crash) has a return
    that is known; the steps of one cut short (a time limit, the end of the data) get
    -inf, which bounds nothing."""
    count = len(data["reward"])
    index = torch.arange(count)
    episode = data["episode_id"]
    first = torch.ones(count, dtype=torch.bool)
    first[1:] = episode[1:] != episode[:-1]
    last = torch.roll(first, -1)
    start = torch.cummax(torch.where(first, index, 0), dim=0).values
    end = torch.cummin(torch.where(last, index, count).flip(0), dim=0).values.flip(0)
    # G_t = gamma^-t sum_{j >= t} gamma^j r_j within the episode, t counted from its first
    # step: a reversed cumulative sum less the part after the episode's end (float64, as
    # gamma^-t for t ~ 1000 steps is ~2e4)
    t = (index - start).double()
    suffix = torch.cat(
        [(gamma**t * data["reward"].double()).flip(0).cumsum(0).flip(0), torch.zeros(1, dtype=torch.float64)]
    )
    returns = (suffix[index] - suffix[end + 1]) / gamma**t
    known = data["terminated"].bool()[end]
    return torch.where(known, returns, -torch.inf).float()
