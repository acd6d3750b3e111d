"""The fast variants of CPO and TRPO: the Fisher-vector product in closed form, the critics aside.

:class:`FastCPO` changes two hooks of :class:`~safecl.agents.cpo.CPO`. The conjugate gradient's
products with the Fisher come from :func:`gaussian_fisher_vector_product` (a forward-mode and a
backward pass by hand) instead of double back-propagation; and, as the critics do not depend on
the actor's step, their passes start before it (in the critics' process, with
``processes >= 2``, they run during the trust-region step) and are collected after it.
"""

from __future__ import annotations

from typing import Callable

import torch

from safecl.agents.base import UpdateProgress
from safecl.agents.buffer import RolloutBatch
from safecl.agents.cpo import CPO, TRPO
from safecl.agents.ewc import EWC
from safecl.agents.networks import GaussianActor, linear_layers
from safecl.config import TrainConfig
from safecl.fast.base import FastAgent, subnormals_flushed
from safecl.fast.critics import CriticPair
from safecl.fast.networks import (
    StackedMLP,
    stacked_mlp_backward,
    stacked_mlp_forward,
    stacked_mlp_jvp,
    tanh_derivatives,
)


class FastCPO(FastAgent, CPO):
    """CPO with the closed-form Fisher-vector product and the critics' passes started first."""

    def __init__(self, cfg: TrainConfig, obs_dim: int, act_dim: int, ewc: EWC | None = None) -> None:
        super().__init__(cfg, obs_dim, act_dim, ewc)
        self.critic_pair = CriticPair(self.model, (self.reward_critic_opt, self.cost_critic_opt),
                                      cfg, cfg.trust_region_critic_minibatch)
        self._critics_done: Callable[[], tuple[list[float], int]] | None = None

    def update(self, batch: RolloutBatch, progress: UpdateProgress) -> dict[str, float]:
        cfg = self.cfg
        with subnormals_flushed():
            # The permutations are drawn now, before the actor's step, which draws none.
            self._critics_done = self.critic_pair.start_passes(
                batch, self.generator, cfg.trust_region_critic_minibatch, cfg.trust_region_critic_iters)
            return super().update(batch, progress)

    def update_critics(self, batch: RolloutBatch) -> tuple[list[float], int]:
        """The passes started by :meth:`update`, waited for."""
        done, self._critics_done = self._critics_done, None
        return done()

    def fisher_product(
        self, batch: RolloutBatch, old_mean: torch.Tensor, old_log_std: torch.Tensor
    ) -> Callable[[torch.Tensor], torch.Tensor]:
        return gaussian_fisher_vector_product(self.model.actor, batch.obs, self.cfg.cg_damping,
                                              self.kl_scale)


class FastTRPO(FastCPO, TRPO):
    """TRPO (CPO without the constraint) on :class:`FastCPO`."""


def gaussian_fisher_vector_product(
    actor: GaussianActor, obs: torch.Tensor, damping: float = 0.1, kl_scale: float = 1.0
) -> Callable[[torch.Tensor], torch.Tensor]:
    """:func:`~safecl.agents.trust_region.fisher_vector_product` of a Gaussian policy with a state-independent log-std, in
    closed form: the same Hessian of the mean KL at the current parameters, without autograd.

    With KL = sum_j [log s_j - log s0_j + (s0_j^2 + (mu0_j - mu_j)^2) / (2 s_j^2) - 1/2], at
    theta = theta_old (mu = mu0, s = s0) every term with a factor mu - mu0 vanishes, and so do the
    second derivatives of mu itself (they multiply d KL / d mu = 0), leaving

        H = [ 2 I                0                          ]   (log-std block)
            [ 0     (1/N) sum_n J_n^T diag(1 / s^2) J_n     ]   (mean network block)

    with J_n the Jacobian of mu(s_n) in the mean network's parameters. A product is one
    forward-mode pass (:func:`stacked_mlp_jvp`) and one hand-written backward
    (:func:`stacked_mlp_backward`) over the batch; the vector is laid out as
    :func:`~safecl.agents.trust_region.flat_params` of ``actor`` lays it out. ``kl_scale`` multiplies the KL (and so H, not
    the damping): 1/A gives the Fisher of the per-dimension mean KL.
    """
    layers = linear_layers(actor.mean)
    net = StackedMLP([layers[0].in_features] + [l.out_features for l in layers], k=1)
    theta = torch.zeros(net.layout.size)
    views = net.layout.views(theta)
    slot_of = {id(p): (index, k) for p, index, k in net.slots([actor.mean])}
    for param, (index, k) in ((p, slot_of[id(p)]) for p in actor.mean.parameters()):
        views[index][k].copy_(param.detach())
    order = list(actor.parameters())
    sizes = [p.numel() for p in order]
    with torch.no_grad():
        acts = stacked_mlp_forward(views, obs)
        derivs = tanh_derivatives(acts)
        scale = (-2 * actor.log_std.detach()).exp() * (kl_scale / obs.shape[0])

    @torch.no_grad()
    def product(v: torch.Tensor) -> torch.Tensor:
        pieces = dict(zip(map(id, order), torch.split(v, sizes)))
        tangents = [torch.empty(0)] * len(views)
        for param in actor.mean.parameters():
            index, k = slot_of[id(param)]
            tangents[index] = pieces[id(param)].view(views[index].shape)
        jv = stacked_mlp_jvp(views, acts, tangents, derivs)
        grads = stacked_mlp_backward(views, acts, jv * scale, derivs=derivs)
        out = {id(actor.log_std): (2 * kl_scale) * pieces[id(actor.log_std)]}
        for param in actor.mean.parameters():
            out[id(param)] = grads[slot_of[id(param)][0]].reshape(-1)
        return torch.cat([out[id(p)] for p in order]) + damping * v

    return product
