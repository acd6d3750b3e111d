"""The fast variant of PPO (and of Safe EWC, PPO-Lagrangian and CPPO-PID, which change its advantage
only).

:class:`FastPPO` overrides :meth:`PPO.minibatch_passes <safecl.agents.ppo.PPO.minibatch_passes>`:
the same passes over the same minibatches, each minibatch step one function on flat parameter
vectors (:func:`ppo_minibatch_update_`: the actor's step with the gradient written out, then both
critics'), optionally compiled, the critics' half optionally in a second process.

A step's arguments are named structures, which ``torch.compile`` takes as it takes tuples: the
packed minibatch's columns (:class:`PPOColumns`, read back as a :class:`PPOMinibatch`), the
flat Adam states (:class:`~safecl.fast.steps.AdamState`), the EWC quadratic
(:class:`EWCQuadratic`) and the step's constants (:class:`PPOStepSettings`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import torch

from safecl.agents.base import UpdateProgress, gaussian_kl
from safecl.agents.buffer import RolloutBatch
from safecl.agents.cppo_pid import CPPOPID
from safecl.agents.ewc import EWC
from safecl.agents.networks import GaussianActor, linear_layers
from safecl.agents.ppo import PPO
from safecl.agents.ppo_lag import PPOLagrangian
from safecl.agents.safe_ewc import SafeEWC
from safecl.config import TrainConfig
from safecl.fast.base import FastAgent, subnormals_flushed
from safecl.fast.critics import CriticPair, CriticSettings, critic_pair_gradients, critic_pair_update_
from safecl.fast.networks import FlatLayout, StackedMLP, stacked_mlp_backward, stacked_mlp_forward, unflatten
from safecl.fast.steps import (
    UNROLL,
    AdamSettings,
    AdamState,
    CompiledStep,
    FlatAdam,
    adam_update_,
    clip_grad_norms,
    run_minibatches,
)

LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


class PPOColumns(NamedTuple):
    """The column layout of a packed PPO minibatch (:func:`pack_minibatch_columns`).

    ``obs_dim`` observation columns, ``act_dim`` action columns, then one column each of
    log pi_old, the advantage, the reward return and the cost return.
    """

    obs_dim: int
    act_dim: int

    @property
    def width(self) -> int:
        """The number of columns."""
        return self.obs_dim + self.act_dim + 4


class PPOMinibatch(NamedTuple):
    """A packed minibatch's fields, views of its columns (:func:`minibatch_fields`)."""

    obs: torch.Tensor
    act: torch.Tensor
    logp: torch.Tensor
    """log pi_old(a|s), the behaviour policy's log-probability."""
    adv: torch.Tensor
    """The advantage the surrogate maximises (:meth:`PPO.policy_advantage
    <safecl.agents.ppo.PPO.policy_advantage>`)."""
    returns: torch.Tensor
    """The critics' targets, ``(..., B, 2)``: reward then cost lambda-returns."""


def pack_minibatch_columns(batch: RolloutBatch, advantage: torch.Tensor) -> torch.Tensor:
    """The batch's rows as one tensor laid out as :class:`PPOColumns`, so that one index
    (a permutation, a minibatch's slice) moves all fields together."""
    return torch.cat([batch.obs, batch.act, batch.logp[:, None], advantage[:, None],
                      batch.ret_r[:, None], batch.ret_c[:, None]], -1)


def minibatch_fields(mb: torch.Tensor, columns: PPOColumns) -> PPOMinibatch:
    """Views of the fields of a packed minibatch ``(..., B, width)``: any leading axes (a batch of
    seeds, :mod:`safecl.fast.seeds`) are kept."""
    o, a = columns.obs_dim, columns.act_dim
    return PPOMinibatch(mb[..., :o], mb[..., o : o + a], mb[..., o + a], mb[..., o + a + 1],
                        mb[..., o + a + 2 : o + a + 4])


class EWCQuadratic(NamedTuple):
    """The EWC penalty's sum over tasks as one quadratic on the flat actor (:meth:`FlatActor.ewc_terms`):
    lambda * sum_i w_i (theta_i - m_i)^2 + c, ``const`` already times lambda."""

    weight: torch.Tensor
    anchor: torch.Tensor
    const: torch.Tensor


class PPOConstants(NamedTuple):
    """The actor's constants of a PPO minibatch step (Python numbers: constants of a compiled graph)."""

    clip_ratio: float
    """eps of the clipped surrogate."""
    max_grad_norm: float
    """The clip of the actor's gradient norm (and, joint, of all three networks' together)."""
    ewc_lambda: float
    """lambda of the EWC penalty's value (0 without EWC)."""
    ewc_grad_lambda: float
    """lambda of its gradient: :attr:`~safecl.agents.ewc.EWC.gradient_strength` (0 with live anchors)."""
    joint_clip: bool
    """``grad_clip == "joint"``: actor and critics clipped on the norm of their three gradients."""


class PPOStepSettings(NamedTuple):
    """Everything constant in a PPO minibatch step: layouts, constants and both groups' Adam settings."""

    columns: PPOColumns
    actor_shapes: tuple
    """The flat actor's layout (:attr:`FlatActor.layout`)."""
    constants: PPOConstants
    actor_adam: AdamSettings
    critics: CriticSettings


class FastPPO(FastAgent, PPO):
    """PPO's minibatch passes on flat vectors (see :meth:`minibatch_passes`)."""

    def __init__(self, cfg: TrainConfig, obs_dim: int, act_dim: int, ewc: EWC | None = None) -> None:
        super().__init__(cfg, obs_dim, act_dim, ewc)
        self.critic_pair = CriticPair(self.model, (self.reward_critic_opt, self.cost_critic_opt),
                                      cfg, cfg.minibatch_size, allow_remote=cfg.grad_clip != "joint")
        self.flat_actor = FlatActor(self.model.actor, self.actor_opt)
        self.unroll = UNROLL if self.compiled else 1
        self.fast_steps = CompiledStep(ppo_minibatch_updates_, self.compiled)
        self.actor_steps = CompiledStep(ppo_actor_updates_, self.compiled)

    def update(self, batch: RolloutBatch, progress: UpdateProgress) -> dict[str, float]:
        with subnormals_flushed():
            return super().update(batch, progress)

    def step_settings(self) -> PPOStepSettings:
        """The constants of this agent's minibatch steps now (the EWC strength is part of the
        checkpointed state, so they are read at each update)."""
        cfg, ewc = self.cfg, self.ewc
        constants = PPOConstants(cfg.clip_ratio, cfg.max_grad_norm,
                                 ewc.strength if ewc is not None else 0.0,
                                 ewc.gradient_strength if ewc is not None else 0.0,
                                 cfg.grad_clip == "joint")
        columns = PPOColumns(self.flat_actor.net.sizes[0], self.flat_actor.net.sizes[-1])
        return PPOStepSettings(columns, self.flat_actor.layout.shapes, constants,
                               self.flat_actor.adam.settings, self.critic_pair.settings)

    @torch.no_grad()
    def minibatch_passes(
        self, batch: RolloutBatch, advantage: torch.Tensor, progress: UpdateProgress
    ) -> tuple[dict[str, float], int, int, float]:
        """:meth:`PPO.minibatch_passes <safecl.agents.ppo.PPO.minibatch_passes>` on flat vectors:
        :func:`ppo_minibatch_update_` per minibatch.

        The same minibatches (the same ``randperm`` draws, taken as contiguous slices of the
        batch permuted once per pass), the same Adam steps and clipping, the same KL early stop;
        the losses are summed in double precision as the plain loop sums them. Compiled, each
        call runs :data:`~safecl.fast.steps.UNROLL` minibatch steps in order. With a second
        process (``processes >= 2``) the actor's half runs here (:func:`ppo_actor_update_`) while
        the critics' half of the same pass runs there. A non-finite loss is detected at the end
        of its pass (the plain loop stops at the minibatch): either way the epoch fails and the
        run keeps its last checkpoint.
        """
        cfg, actor, critics = self.cfg, self.flat_actor, self.critic_pair
        n, size = len(batch), cfg.minibatch_size
        per_pass = -(-n // size)
        actor.adam.load()
        critics.begin(batch)
        count = cfg.update_iters * per_pass
        schedule = torch.cat([actor.adam.schedule(actor.adam.lr(), count),
                              critics.adam.schedule(critics.adam.lr(), count)], 1)
        ewc = actor.ewc_terms(self.ewc)
        packed = pack_minibatch_columns(batch, advantage)
        settings = self.step_settings()
        old_mean, old_log_std = actor.mean(batch.obs), actor.log_std().clone()

        sums = torch.zeros(4, dtype=torch.float64)
        steps, passes, kl = 0, 0, 0.0
        for passes in range(1, cfg.update_iters + 1):
            perm = torch.randperm(n, generator=self.generator)
            data, rows = packed[perm], schedule[steps : steps + per_pass]
            if critics.remote:  # the critics' pass runs in the other process meanwhile
                critics.run_pass(perm, size, rows[:, 2:])
                sums[:2] += run_minibatches(self.actor_steps, data, size, rows, self.unroll,
                                            actor.adam.state, ewc, settings)
            else:
                sums += run_minibatches(self.fast_steps, data, size, rows, self.unroll,
                                        actor.adam.state, critics.adam.state, ewc, settings)
            steps += per_pass
            kl = gaussian_kl(old_mean, old_log_std, actor.mean(batch.obs), actor.log_std()).mean().item()
            if critics.remote:  # collected after the KL, which thus overlaps the critics' pass
                sums[2:] += critics.pass_sums()
            if not torch.isfinite(sums).all():
                raise FloatingPointError(f"non-finite loss in pass {passes} at epoch {progress.epoch}")
            if kl > cfg.target_kl:
                break
        actor.adam.step += steps
        actor.adam.store()
        critics.end(fused_steps=0 if critics.remote else steps)
        return dict(zip(LOSS_NAMES, sums.tolist())), steps, passes, kl


LOSS_NAMES = ("actor", "ewc", "reward_critic", "cost_critic")
"""The losses of a PPO minibatch step in the order its functions return them: surrogate, EWC
penalty, reward critic's, cost critic's (the keys of :meth:`PPO.minibatch_passes
<safecl.agents.ppo.PPO.minibatch_passes>`'s sums)."""


class FastSafeEWC(FastPPO, SafeEWC):
    """Safe EWC's reward shaping on :class:`FastPPO`."""


class FastPPOLagrangian(FastPPO, PPOLagrangian):
    """PPO-Lagrangian's advantage on :class:`FastPPO`."""


class FastCPPOPID(FastPPO, CPPOPID):
    """CPPO-PID's advantage (PPO-Lagrangian's, with the PID multiplier) on :class:`FastPPO`."""


class FlatActor:
    """The Gaussian actor as one flat vector (mean MLP as a :class:`StackedMLP` with k = 1, then
    log_std) with its Adam state."""

    def __init__(self, actor: GaussianActor, optimizer: torch.optim.Optimizer) -> None:
        layers = linear_layers(actor.mean)
        self.net = StackedMLP([layers[0].in_features] + [l.out_features for l in layers], k=1)
        self.layout = FlatLayout([*self.net.layout.shapes, (1, actor.log_std.shape[0])])
        log_std_slot = (actor.log_std, len(self.layout.shapes) - 1, 0)
        slots = [(optimizer, *slot) for slot in [*self.net.slots([actor.mean]), log_std_slot]]
        self.adam = FlatAdam(self.layout, slots)
        names = {id(p): name for name, p in actor.named_parameters()}
        self.names = [names[id(p)] for _, p, _, _ in slots]
        """The actor's parameter names in slot order (the keys of the EWC memory)."""

    def mean(self, obs: torch.Tensor) -> torch.Tensor:
        """The action mean at the flat parameters."""
        params = self.layout.views(self.adam.theta)[:-1]
        return stacked_mlp_forward(params, obs)[-1][0]

    def log_std(self) -> torch.Tensor:
        return self.layout.views(self.adam.theta)[-1][0]

    def ewc_terms(self, ewc: EWC | None) -> EWCQuadratic:
        """The EWC penalty as lambda * sum_i w_i (theta_i - m_i)^2 + c on the flat layout.

        (w, m, c) from :meth:`EWC.quadratic`; all zero without EWC or before the first task ends.
        """
        weight, anchor = torch.zeros(self.layout.size), torch.zeros(self.layout.size)
        if ewc is None or not ewc.memory:
            return EWCQuadratic(weight, anchor, torch.zeros(()))
        w, m, const = ewc.quadratic()
        for (_, _, index, net), name in zip(self.adam.slots, self.names):
            self.layout.views(weight)[index][net].copy_(w[name])
            self.layout.views(anchor)[index][net].copy_(m[name])
        return EWCQuadratic(weight, anchor, torch.tensor(ewc.strength * const, dtype=torch.float32))


def clipped_surrogate_gradient(
    act: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor, logp_old: torch.Tensor,
    adv: torch.Tensor, clip_ratio: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The clipped surrogate of a Gaussian policy and its gradient in the mean and the log-std.

    Over the last axes, any leading ones kept (one agent, or a batch of seeds): ``act`` and
    ``mean`` are ``(..., B, A)``, ``log_std`` broadcasts against them, ``logp_old`` and ``adv``
    are ``(..., B)``. Returns (surrogate ``(...)``, d/d mean ``(..., B, A)``, d/d log_std
    ``(..., A)``).

    With r = exp(log pi - log pi_old), the surrogate -mean(min(r A, clip(r) A)) has
    d/d log pi = -r A / B except where the clip is active (r > 1 + eps with A > 0, or r < 1 - eps
    with A < 0), where it is 0 (autograd's rule for min and clamp gives the same, ties
    included). For log pi = sum_j -(a_j - mu_j)^2 / (2 s_j^2) - log s_j - log sqrt(2 pi):
    d/d mu_j = (a_j - mu_j) / s_j^2 and d/d log s_j = (a_j - mu_j)^2 / s_j^2 - 1.
    """
    std = log_std.exp()
    var = std**2
    diff = act - mean
    logp = (-(diff**2) / (2 * var) - std.log() - LOG_SQRT_2PI).sum(-1)
    ratio = torch.exp(logp - logp_old)
    clipped = torch.clamp(ratio, 1 - clip_ratio, 1 + clip_ratio) * adv
    surrogate = -torch.min(ratio * adv, clipped).mean(-1)
    clip_active = ((ratio > 1 + clip_ratio) & (adv > 0)) | ((ratio < 1 - clip_ratio) & (adv < 0))
    d_logp = torch.where(clip_active, 0.0, -(ratio * adv) / adv.shape[-1]).unsqueeze(-1)
    d_log_std = (d_logp * (diff**2 / var - 1)).sum(-2)
    return surrogate, d_logp * diff / var, d_log_std


def ewc_penalty_gradient(
    theta: torch.Tensor, ewc: EWCQuadratic, constants: PPOConstants
) -> tuple[torch.Tensor, torch.Tensor]:
    """The EWC penalty lambda sum_i w_i (theta_i - m_i)^2 + c over the last axis and its gradient
    2 lambda' w (theta - m): (penalty ``(...)``, gradient shaped like ``theta``).

    lambda' is :attr:`~safecl.agents.ewc.EWC.gradient_strength`: lambda with frozen anchors, 0
    with live ones (whose penalty has no gradient).
    """
    offset = theta - ewc.anchor
    penalty = constants.ewc_lambda * (ewc.weight * offset * offset).sum(-1) + ewc.const
    return penalty, (2 * constants.ewc_grad_lambda) * ewc.weight * offset


def ppo_actor_gradient(
    mb: PPOMinibatch, theta: torch.Tensor, ewc: EWCQuadratic, actor_shapes: tuple,
    constants: PPOConstants,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The actor's loss gradient on a PPO minibatch, not yet clipped: (gradient, (surrogate, EWC penalty)).

    ``theta`` is the flat actor laid out as ``actor_shapes`` (the mean network as a
    :class:`~safecl.fast.networks.StackedMLP` with k = 1, then log_std). The surrogate's
    gradient in the mean and the log-std (:func:`clipped_surrogate_gradient`), back through the
    mean network by hand (:func:`~safecl.fast.networks.stacked_mlp_backward`), plus the EWC
    penalty's (:func:`ewc_penalty_gradient`).
    """
    params = unflatten(theta, actor_shapes)
    acts = stacked_mlp_forward(params[:-1], mb.obs)
    surrogate, d_mean, d_log_std = clipped_surrogate_gradient(
        mb.act, acts[-1][0], params[-1][0], mb.logp, mb.adv, constants.clip_ratio)
    grads = stacked_mlp_backward(params[:-1], acts, d_mean.unsqueeze(0))
    penalty, ewc_grad = ewc_penalty_gradient(theta, ewc, constants)
    grad = torch.cat([*(g.reshape(-1) for g in grads), d_log_std]) + ewc_grad
    return grad, torch.stack([surrogate, penalty])


def ppo_actor_update_(
    mb: torch.Tensor, schedule: torch.Tensor, actor: AdamState, ewc: EWCQuadratic,
    settings: PPOStepSettings,
) -> torch.Tensor:
    """The actor's half of a PPO minibatch step on flat vectors; returns (surrogate, EWC penalty).

    :func:`ppo_actor_gradient`, clipped on its own norm, then Adam, as the plain agent takes them.
    ``mb`` is packed as ``settings.columns``; ``actor`` is updated in place; ``schedule``
    starts with the actor's Adam scalars (:meth:`FlatAdam.schedule`).
    """
    constants = settings.constants
    grad, losses = ppo_actor_gradient(minibatch_fields(mb, settings.columns), actor.theta, ewc,
                                      settings.actor_shapes, constants)
    grad = clip_grad_norms([grad.unsqueeze(0)], constants.max_grad_norm)[0][0]
    adam_update_(actor, grad, schedule[0], schedule[1], settings.actor_adam)
    return losses


def ppo_minibatch_update_(
    mb: torch.Tensor, schedule: torch.Tensor, actor: AdamState, critics: AdamState,
    ewc: EWCQuadratic, settings: PPOStepSettings,
) -> torch.Tensor:
    """A whole PPO minibatch step; returns (surrogate, EWC penalty, reward critic loss, cost critic loss).

    Per network (``settings.constants.joint_clip`` false): :func:`ppo_actor_update_`, then both
    critics' (:func:`~safecl.fast.critics.critic_pair_update_`, on the returns in ``mb``).
    Joint: the three gradients scaled together by min(1, max_norm / (||g|| + 1e-6)), ||g|| the
    norm of all of them, as ``clip_grad_norm_`` over the three networks' parameters.
    """
    constants, critic_settings = settings.constants, settings.critics
    fields = minibatch_fields(mb, settings.columns)
    targets = fields.returns.t()
    if not constants.joint_clip:
        actor_losses = ppo_actor_update_(mb, schedule, actor, ewc, settings)
        critic_losses = critic_pair_update_(critics, fields.obs, targets, schedule[2:], critic_settings)
        return torch.cat([actor_losses, critic_losses])
    actor_grad, actor_losses = ppo_actor_gradient(fields, actor.theta, ewc, settings.actor_shapes,
                                                  constants)
    critic_grads, critic_losses = critic_pair_gradients(critics.theta, fields.obs, targets,
                                                        critic_settings.shapes, critic_settings.l2)
    norm = (actor_grad.square().sum() + sum(g.square().sum() for g in critic_grads)).sqrt()
    coef = torch.clamp(constants.max_grad_norm / (norm + 1e-6), max=1.0)
    adam_update_(actor, actor_grad * coef, schedule[0], schedule[1], settings.actor_adam)
    critic_grad = torch.cat([g.reshape(-1) for g in critic_grads]) * coef
    adam_update_(critics, critic_grad, schedule[2], schedule[3], critic_settings.adam)
    return torch.cat([actor_losses, critic_losses])


def ppo_actor_updates_(mbs: torch.Tensor, schedules: torch.Tensor, *rest: Any) -> torch.Tensor:
    """:func:`ppo_actor_update_` on ``k`` consecutive minibatches ``(k, B, F)``: ``(k, 2)``."""
    return torch.stack([ppo_actor_update_(mbs[j], schedules[j], *rest) for j in range(mbs.shape[0])])


def ppo_minibatch_updates_(mbs: torch.Tensor, schedules: torch.Tensor, *rest: Any) -> torch.Tensor:
    """:func:`ppo_minibatch_update_` on ``k`` consecutive minibatches ``(k, B, F)``: ``(k, 4)``."""
    return torch.stack([ppo_minibatch_update_(mbs[j], schedules[j], *rest)
                        for j in range(mbs.shape[0])])
