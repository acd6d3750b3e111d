"""Policy and critics shared by every agent (SPEC 3).

Actor: an MLP (64-64, tanh) for the Gaussian mean with a state-independent learnable log-std,
initialised to 0. Two critics of the same shape: V_r for the reward and V_c for the safety cost.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
from torch import nn


def mlp(sizes: Sequence[int], output_gain: float) -> nn.Sequential:
    """tanh MLP with orthogonal weights (gain sqrt(2) hidden, ``output_gain`` last) and zero bias."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        linear = nn.Linear(sizes[i], sizes[i + 1])
        last = i == len(sizes) - 2
        nn.init.orthogonal_(linear.weight, gain=output_gain if last else math.sqrt(2))
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if not last:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class GaussianActor(nn.Module):
    """pi(a|s) = N(mu_theta(s), diag(exp(2 log_std)))."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int]) -> None:
        super().__init__()
        self.mean = mlp([obs_dim, *hidden_sizes, act_dim], output_gain=0.01)
        self.log_std = nn.Parameter(torch.zeros(act_dim))

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.mean(obs), self.log_std.exp())

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """log pi(a|s), summed over action dimensions."""
        return self.distribution(obs).log_prob(act).sum(-1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """The module's call is log pi(a|s), so ``torch.func.functional_call`` can take its grad."""
        return self.log_prob(obs, act)


class Critic(nn.Module):
    """V(s): a scalar value per observation."""

    def __init__(self, obs_dim: int, hidden_sizes: Sequence[int]) -> None:
        super().__init__()
        self.net = mlp([obs_dim, *hidden_sizes, 1], output_gain=1.0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).squeeze(-1)

    def l2(self) -> torch.Tensor:
        """Sum of squared weights (biases excluded), the critic's regulariser."""
        return sum((m.weight**2).sum() for m in self.net if isinstance(m, nn.Linear))


class ActorCritic(nn.Module):
    """The three networks of every agent: actor, reward critic, cost critic."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int]) -> None:
        super().__init__()
        self.actor = GaussianActor(obs_dim, act_dim, hidden_sizes)
        self.reward_critic = Critic(obs_dim, hidden_sizes)
        self.cost_critic = Critic(obs_dim, hidden_sizes)

    @torch.no_grad()
    def step(
        self, obs: torch.Tensor, generator: torch.Generator | None, deterministic: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sample actions for a batch of observations: (action, log pi, V_r, V_c).

        Sampling draws from ``generator`` so that a run's randomness is explicit state that a
        checkpoint can save and restore.
        """
        mean = self.actor.mean(obs)
        std = self.actor.log_std.exp()
        if deterministic:
            act = mean
        else:
            noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
            act = mean + std * noise
        logp = torch.distributions.Normal(mean, std).log_prob(act).sum(-1)
        return act, logp, self.reward_critic(obs), self.cost_critic(obs)

    @torch.no_grad()
    def values(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.reward_critic(obs), self.cost_critic(obs)
