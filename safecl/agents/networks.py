"""Policy and critics shared by every agent (spec §3).

Actor: an MLP (64-64, tanh) for the Gaussian mean with a state-independent learnable log-std,
initialised to 0. Two critics of the same shape: V_r for the reward and V_c for the safety cost.
How the linear layers start is :attr:`safecl.config.TrainConfig.init` (see :func:`mlp`).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
import torch
from torch import nn

from safecl.config import INITS


class NonFiniteActorError(FloatingPointError):
    """The actor's mean or standard deviation is NaN, infinite or (the std) zero: the networks
    blew up. The training loop stops the run with it and keeps the last good checkpoint."""


def gaussian(mean: torch.Tensor, std: torch.Tensor) -> torch.distributions.Normal:
    """N(mean, std^2), after checking that ``mean`` is finite and ``std`` finite and positive
    (:class:`NonFiniteActorError` otherwise).

    The check replaces ``torch.distributions``' own argument validation (off here), whose
    ``ValueError`` says no more than "invalid values" over a whole tensor dump; it is made the
    way that validation makes it (``torch._is_all_true``), so it also works under
    ``torch.func.vmap`` (the EWC Fisher's per-sample gradients).
    """
    if not torch._is_all_true(torch.isfinite(mean)):
        raise NonFiniteActorError("the actor's mean is not finite")
    if not torch._is_all_true(torch.isfinite(std) & (std > 0)):
        raise NonFiniteActorError("the actor's standard deviation is not finite and positive")
    return torch.distributions.Normal(mean, std, validate_args=False)


def mlp(sizes: Sequence[int], output_gain: float, init: str = "torch-default") -> nn.Sequential:
    """A tanh MLP of the given layer sizes (no activation after the last layer).

    ``init="torch-default"`` keeps what ``nn.Linear`` draws on construction: W and b uniform in
    +-1/sqrt(fan_in) (Kaiming-uniform with a = sqrt(5)), so a 64 x 64 layer's weights have std
    1/sqrt(3 * 64) = 0.072; the authors' networks start so. ``init="orthogonal"`` redraws the
    weights orthogonal with gain sqrt(2) on hidden layers and ``output_gain`` on the last one,
    and zeroes the biases (Engstrom et al. 2020). Either way the draws come from torch's global
    generator, which the agent seeds.
    """
    if init not in INITS:
        raise ValueError(f"unknown init {init!r}; choose from {INITS}")
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        linear = nn.Linear(sizes[i], sizes[i + 1])
        last = i == len(sizes) - 2
        if init == "orthogonal":
            nn.init.orthogonal_(linear.weight, gain=output_gain if last else math.sqrt(2))
            nn.init.zeros_(linear.bias)
        layers.append(linear)
        if not last:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class GaussianActor(nn.Module):
    """pi(a|s) = N(mu_theta(s), diag(exp(2 log_std)))."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int],
                 init: str = "torch-default") -> None:
        super().__init__()
        self.mean = mlp([obs_dim, *hidden_sizes, act_dim], output_gain=0.01, init=init)
        self.log_std = nn.Parameter(torch.zeros(act_dim))

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        """pi(.|s) (:func:`gaussian`: :class:`NonFiniteActorError` if the networks blew up)."""
        return gaussian(self.mean(obs), self.log_std.exp())

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """log pi(a|s), summed over action dimensions."""
        return self.distribution(obs).log_prob(act).sum(-1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """The module's call is log pi(a|s), so ``torch.func.functional_call`` can take its grad."""
        return self.log_prob(obs, act)


class Critic(nn.Module):
    """V(s): a scalar value per observation."""

    def __init__(self, obs_dim: int, hidden_sizes: Sequence[int], init: str = "torch-default") -> None:
        super().__init__()
        self.net = mlp([obs_dim, *hidden_sizes, 1], output_gain=1.0, init=init)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).squeeze(-1)

    def l2(self) -> torch.Tensor:
        """Sum of squared weights (biases excluded), the critic's regulariser."""
        return sum((m.weight**2).sum() for m in self.net if isinstance(m, nn.Linear))


class ActorCritic(nn.Module):
    """The three networks of every agent: actor, reward critic, cost critic."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int],
                 init: str = "torch-default") -> None:
        super().__init__()
        self.actor = GaussianActor(obs_dim, act_dim, hidden_sizes, init)
        self.reward_critic = Critic(obs_dim, hidden_sizes, init)
        self.cost_critic = Critic(obs_dim, hidden_sizes, init)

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
        logp = gaussian(mean, std).log_prob(act).sum(-1)
        return act, logp, self.reward_critic(obs), self.cost_critic(obs)

    @torch.no_grad()
    def values(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.reward_critic(obs), self.cost_critic(obs)


def linear_layers(net: nn.Sequential) -> list[nn.Linear]:
    """The ``nn.Linear`` layers of an :func:`mlp`, input first."""
    return [m for m in net if isinstance(m, nn.Linear)]


class ActingStep(NamedTuple):
    """What :meth:`ActingPolicy.step` returns for a batch of N observations (float32 arrays)."""

    act: np.ndarray
    """``(N, act_dim)``: the sampled actions, in the policy's [-1, 1]-scaled space."""
    logp: np.ndarray
    """``(N,)``: log pi(a|s) of those actions."""
    value_r: np.ndarray
    """``(N,)``: V_r(s)."""
    value_c: np.ndarray
    """``(N,)``: V_c(s)."""
    next_values: tuple[np.ndarray, np.ndarray] | None
    """(V_r, V_c) of the ``bootstrap`` rows, if any were given."""


class ActingPolicy:
    """What the training loop acts with: the collector's and the evaluation's one boundary with
    the agent, as Stable-Baselines3's policy is (:meth:`safecl.agents.base.Agent.acting_policy`).

    Observations come in and actions go out as float32 numpy arrays, as the environments speak.
    This is the plain one: the networks' own forwards (:meth:`ActorCritic.step`). The fast agents
    hand out :class:`safecl.fast.networks.FusedActorCritic`, which computes the same in one
    numpy forward.
    """

    def __init__(self, model: ActorCritic) -> None:
        self.model = model

    def step(self, obs: np.ndarray, generator: torch.Generator | None,
             bootstrap: np.ndarray | None = None) -> ActingStep:
        """Sample actions for normalised observations ``obs``, with log pi and both values.

        ``bootstrap`` (optional) holds further rows, the previous step's true next states, whose
        values the rollout buffer needs (:meth:`safecl.training.rollout.Collector.bootstrap_rows`): they do
        not depend on this step's actions, so they are evaluated here, with this step's
        observations, and returned in ``next_values``.
        """
        act, logp, v_r, v_c = self.model.step(torch.from_numpy(obs), generator)
        next_values = None if bootstrap is None else self.values(bootstrap)
        return ActingStep(act.numpy(), logp.numpy(), v_r.numpy(), v_c.numpy(), next_values)

    def values(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(V_r, V_c) of a float32 batch of normalised observations."""
        v_r, v_c = self.model.values(torch.from_numpy(obs))
        return v_r.numpy(), v_c.numpy()

    @torch.no_grad()
    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action: the Gaussian's mean."""
        return self.model.actor.mean(torch.from_numpy(obs)).numpy()
