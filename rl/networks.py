"""Actor, twin critic (optionally bounded) and running observation normalisation.

The bounded critic (paper, Appendix B.1): with reward r in {0, -1} scaled by c, and a
crash paying -2/(1-gamma) once and ending the episode, every return lies in
[q_min, 0] with q_min = -2c/(1-gamma). The last layer's output z goes through
q = q_min/2 * (1 - tanh(z + b)), which can never leave that interval; the constant b
puts q at about one step's reward (-c) when z is near zero at initialisation, instead
of at the middle of the range.
"""

from __future__ import annotations

import math

import torch
from torch import nn


def mlp(inputs: int, hidden: tuple[int, ...], outputs: int) -> nn.Sequential:
    """Linear layers with ReLU between them. The ReLU works in place on its layer's fresh
    output (a linear layer's backward does not need that output), which saves one
    allocation and one pass over the activations per hidden layer."""
    layers: list[nn.Module] = []
    size = inputs
    for width in hidden:
        layers += [nn.Linear(size, width), nn.ReLU(inplace=True)]
        size = width
    layers.append(nn.Linear(size, outputs))
    return nn.Sequential(*layers)


NORMALIZER_EPSILON = 1e-8  # added to the variance before its square root


class RunningNormalizer(nn.Module):
    """Per-feature running mean and variance (Welford, batched); frozen in eval mode.

    Updated in place, never re-bound: a captured CUDA graph of the learner's update reads
    these buffers at the addresses it was recorded with."""

    def __init__(self, size: int, clip: float = 10.0) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(size))
        self.register_buffer("var", torch.ones(size))
        self.register_buffer("count", torch.tensor(1e-4))
        self.clip = clip

    @torch.no_grad()
    def update(self, batch: torch.Tensor) -> None:
        batch_mean = batch.mean(dim=0)
        batch_var = batch.var(dim=0, unbiased=False)
        n = batch.shape[0]
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean += delta * n / total
        self.var.copy_((self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / torch.sqrt(self.var + NORMALIZER_EPSILON)).clamp(-self.clip, self.clip)


class Actor(nn.Module):
    def __init__(self, observation_size: int, action_size: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.normalizer = RunningNormalizer(observation_size)
        self.net = mlp(observation_size, hidden, action_size)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(self.normalizer(observation)).float())  # fp32 out under autocast too


class Critic(nn.Module):
    """Two Q networks on (critic observation, action)."""

    def __init__(
        self,
        observation_size: int,
        action_size: int,
        hidden: tuple[int, ...],
        q_min: float | None,
        reward_scale: float,
    ) -> None:
        super().__init__()
        self.normalizer = RunningNormalizer(observation_size)
        self.q1 = mlp(observation_size + action_size, hidden, 1)
        self.q2 = mlp(observation_size + action_size, hidden, 1)
        self.q_min = q_min
        if q_min is not None:
            # q = q_min/2 (1 - tanh(b)) = -reward_scale at z = 0
            self.bias = math.atanh(1.0 - 2.0 * reward_scale / abs(q_min))

    def _bound(self, z: torch.Tensor) -> torch.Tensor:
        if self.q_min is None:
            return z
        return 0.5 * self.q_min * (1.0 - torch.tanh(z + self.bias))

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.cat([self.normalizer(observation), action], dim=1)
        return self._bound(self.q1(x).float()).squeeze(1), self._bound(self.q2(x).float()).squeeze(1)

    def first(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q1 alone, what the actor's loss needs: the second network's forward pass would
        be thrown away (a tenth of an update's matrix work)."""
        x = torch.cat([self.normalizer(observation), action], dim=1)
        return self._bound(self.q1(x).float()).squeeze(1)
