"""Seed-batched PPO minibatch steps: S runs that differ only in seed, updated by one call per step.

At minibatch 64 with 64-64 networks a fast minibatch step (:func:`~safecl.fast.ppo.ppo_minibatch_update_`)
costs more in per-call and per-operation overhead than in arithmetic, and S seeds trained one
after another pay that overhead S times. Here the S seeds' flat vectors are stacked along a
leading seed axis and every operation of the step runs for all of them at once: the actors as S
stacked MLPs (:class:`~safecl.fast.networks.StackedMLP` with k = S, each on its own seed's
observations), the critics as 2S, Adam on ``(S, P)`` matrices. Nothing mixes seeds: row s of
every result is what seed s's own step computes, to float rounding.

The layout: seed s's actor is row s of an ``(S, P_a)`` matrix laid out as its
:class:`~safecl.fast.ppo.FlatActor` (``FlatActor.adam.theta``), its two critics row s of an
``(S, P_c)`` matrix laid out as its :class:`~safecl.fast.critics.CriticPair`, and the Adam
moments alike (:class:`~safecl.fast.steps.AdamState` with ``(S, P)`` fields), so stacking the
agents' states and writing them back are copies of whole rows. A step's minibatch is
``(S, B, F)``, each seed's rows packed as :class:`~safecl.fast.ppo.PPOColumns`; its Adam scalars
``(S, 4)``, one row of each seed's own schedule (:meth:`~safecl.fast.steps.FlatAdam.schedule`).

The KL early stop ends a seed's passes while others go on. A stopped seed still rides along
in the batched call, but a mask ``active`` (S,) keeps its parameters, moments and step count
as they were: every update is theta <- where(active_s, theta', theta), so the compiled graph is
one whichever seeds run. :class:`SeedBatch` drives the passes for S
:class:`~safecl.fast.ppo.FastPPO` agents (PPO, PPO+EWC, Safe EWC, PPO-Lagrangian, CPPO-PID:
they differ only in the advantage, computed before the passes), each seed's minibatch order
drawn from its own generator, so that each seed's update is the one it takes alone;
:meth:`SeedBatch.update` is the agents' whole update, which training's seed batches call
(:mod:`safecl.training.seed_batch`).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

import torch

from safecl.agents.base import UpdateProgress, gaussian_kl
from safecl.agents.buffer import RolloutBatch
from safecl.fast.base import subnormals_flushed
from safecl.fast.critics import CriticSettings, stacked_critic_gradients
from safecl.fast.networks import stacked_mlp_backward, stacked_mlp_forward
from safecl.fast.ppo import (
    LOSS_NAMES,
    EWCQuadratic,
    FastPPO,
    PPOConstants,
    PPOMinibatch,
    PPOStepSettings,
    clipped_surrogate_gradient,
    ewc_penalty_gradient,
    minibatch_fields,
    pack_minibatch_columns,
)
from safecl.fast.steps import UNROLL, AdamSettings, AdamState, CompiledStep, clip_grad_norms, minibatch_groups


def seed_views(flat: torch.Tensor, shapes: Sequence[tuple[int, ...]]) -> list[torch.Tensor]:
    """The tensors of ``S`` seeds' flat vectors ``(S, P)``, each of one layout ``shapes``.

    A block ``(k, *rest)`` of the layout (k stacked networks) comes back as ``(S * k, *rest)``,
    seed s's networks at rows s k, ..., s k + k - 1: the S seeds' k networks as one stack of
    S k networks. For k = 1 (the actor) these are views of ``flat``; for k = 2 (the critics)
    copies, as the seed and network axes do not merge in place: read them, do not write them.
    """
    seeds, offset, out = flat.shape[0], 0, []
    for shape in shapes:
        n = math.prod(shape)
        out.append(flat[:, offset : offset + n].reshape(seeds * shape[0], *shape[1:]))
        offset += n
    return out


def seed_flat(blocks: Sequence[torch.Tensor], seeds: int) -> torch.Tensor:
    """The inverse of :func:`seed_views`: blocks ``(S * k, *rest)`` laid end to end per seed, ``(S, P)``."""
    return torch.cat([block.reshape(seeds, -1) for block in blocks], 1)


def seed_actor_gradient(
    mb: PPOMinibatch, theta: torch.Tensor, ewc: EWCQuadratic, actor_shapes: tuple,
    constants: PPOConstants,
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`~safecl.fast.ppo.ppo_actor_gradient` for S seeds: (gradients ``(S, P_a)``, losses ``(S, 2)``).

    ``mb``'s fields are ``(S, B, ...)``, ``theta`` and the EWC weight and anchor ``(S, P_a)``,
    the EWC constant ``(S,)``. The S mean networks run as one stack (k = S), seed s's on its
    own observations; the surrogate's gradient in mean and log-std
    (:func:`~safecl.fast.ppo.clipped_surrogate_gradient`, with r_s = exp(log pi_s - log pi_old,s)
    and the mean over each seed's own B rows) goes back through them by hand, and
    2 lambda' w_s (theta_s - m_s) is added (:func:`~safecl.fast.ppo.ewc_penalty_gradient`).
    Losses: (surrogate, EWC penalty) per seed.
    """
    seeds = theta.shape[0]
    params = seed_views(theta, actor_shapes)
    acts = stacked_mlp_forward(params[:-1], mb.obs)
    surrogate, d_mean, d_log_std = clipped_surrogate_gradient(
        mb.act, acts[-1], params[-1].unsqueeze(-2), mb.logp, mb.adv, constants.clip_ratio)
    grads = stacked_mlp_backward(params[:-1], acts, d_mean)
    penalty, ewc_grad = ewc_penalty_gradient(theta, ewc, constants)
    return seed_flat([*grads, d_log_std], seeds) + ewc_grad, torch.stack([surrogate, penalty], -1)


def seed_critic_gradients(
    theta: torch.Tensor, obs: torch.Tensor, returns: torch.Tensor, settings: CriticSettings,
) -> tuple[list[torch.Tensor], torch.Tensor]:
    """Both critics of S seeds, not yet clipped: (gradient blocks ``(2S, ...)``, losses ``(S, 2)``).

    ``theta`` is ``(S, P_c)``, ``obs`` ``(S, B, obs_dim)``, ``returns`` ``(S, B, 2)``. The 2S
    critics run as one stack (:func:`~safecl.fast.critics.stacked_critic_gradients`), critic
    2s + j on seed s's observations and target j (reward, cost): Loss = mean((V - target)^2)
    + l2 * sum of squared weights for each. The gradient comes back by layer with the 2S
    critics on the leading axis, as :func:`~safecl.fast.steps.clip_grad_norms` wants it.
    """
    seeds, rows = obs.shape[0], obs.shape[1]
    per_critic_obs = obs.unsqueeze(1).expand(seeds, 2, *obs.shape[1:]).reshape(2 * seeds, *obs.shape[1:])
    targets = returns.transpose(1, 2).reshape(2 * seeds, rows)
    grads, losses = stacked_critic_gradients(seed_views(theta, settings.shapes), per_critic_obs,
                                             targets, settings.l2)
    return grads, losses.view(seeds, 2)


def seed_clip_critic_gradients(blocks: Sequence[torch.Tensor], max_norm: float,
                               seeds: int) -> list[torch.Tensor]:
    """:func:`~safecl.fast.steps.clip_grad_norms` of S seeds' 2S critics, each on its own norm,
    every seed's norms summed over its layers exactly as its pair's alone.

    A critic's squared norm is the sum over its layers of their squared sums, a reduction over
    the layer axis of an ``(L, 2)`` block for one agent's pair. Over the ``(L, 2S)`` block of all
    seeds at once the same sums round differently (the reduction is vectorised across more
    columns), which a norm near ``max_norm`` turns into a different clip; reduced per seed on its
    own ``(L, 2)`` block, a seed's clipped gradients are bit for bit those of its step alone.
    """
    squares = torch.stack([g.reshape(2 * seeds, -1).square().sum(1) for g in blocks])
    norm = torch.cat([squares[:, 2 * s : 2 * s + 2].contiguous().sum(0) for s in range(seeds)]).sqrt()
    coef = torch.clamp(max_norm / (norm + 1e-6), max=1.0)
    return [g * coef.view(2 * seeds, *([1] * (g.dim() - 1))) for g in blocks]


def masked_adam_update_(
    state: AdamState, grad: torch.Tensor, neg_step_size: torch.Tensor,
    bias_correction2_sqrt: torch.Tensor, settings: AdamSettings, active: torch.Tensor,
) -> None:
    """:func:`~safecl.fast.steps.adam_update_` of S seeds' rows ``(S, P)``, where ``active`` (S,) says so.

    Each seed's step uses its own scalars (``neg_step_size`` and ``bias_correction2_sqrt``,
    ``(S,)``: its own step count t_s and learning rate); the operations per element are those of
    :func:`~safecl.fast.steps.adam_update_`. The new (theta, m, v) of every seed are computed,
    then written only to the active seeds' rows: x <- where(active_s, x', x), so an inactive
    seed's parameters and moments stay bit for bit what they were.
    """
    beta1, beta2 = settings.betas
    exp_avg = state.exp_avg.lerp(grad, 1 - beta1)
    exp_avg_sq = state.exp_avg_sq.mul(beta2).addcmul_(grad, grad, value=1 - beta2)
    denom = (exp_avg_sq.sqrt() / bias_correction2_sqrt.unsqueeze(1)).add_(settings.eps)
    theta = state.theta + neg_step_size.unsqueeze(1) * exp_avg / denom
    keep = active.unsqueeze(1)
    for old, new in zip(state, AdamState(theta, exp_avg, exp_avg_sq)):
        old.copy_(torch.where(keep, new, old))


def seed_minibatch_update_(
    mb: torch.Tensor, schedule: torch.Tensor, active: torch.Tensor, actor: AdamState,
    critics: AdamState, ewc: EWCQuadratic, settings: PPOStepSettings,
) -> torch.Tensor:
    """:func:`~safecl.fast.ppo.ppo_minibatch_update_` of S seeds at once; returns the losses ``(S, 4)``.

    ``mb`` is ``(S, B, F)``, packed as ``settings.columns``; ``schedule`` ``(S, 4)``: each seed's
    actor and critic Adam scalars (:meth:`~safecl.fast.steps.FlatAdam.schedule`); ``active``
    (S,) bool: the seeds that take the step (:func:`masked_adam_update_`). Per network
    (``joint_clip`` false) each seed's actor and each of its critics is clipped on its own norm,
    g <- g min(1, max_norm / (||g|| + 1e-6)) (:func:`seed_clip_critic_gradients`); joint, seed
    s's three gradients share one factor, ||g_s|| the norm of all three, its squares added in the
    order the single-seed step adds them. The losses (surrogate, EWC penalty, reward critic, cost
    critic) of an inactive seed are computed too: the caller drops them.
    """
    constants, critic_settings, seeds = settings.constants, settings.critics, mb.shape[0]
    fields = minibatch_fields(mb, settings.columns)
    actor_grad, actor_losses = seed_actor_gradient(fields, actor.theta, ewc, settings.actor_shapes,
                                                   constants)
    critic_blocks, critic_losses = seed_critic_gradients(critics.theta, fields.obs, fields.returns,
                                                         critic_settings)
    if constants.joint_clip:
        critic_squares = 0
        for block in critic_blocks:  # layer by layer, as the single-seed step adds them
            critic_squares = critic_squares + block.reshape(seeds, -1).square().sum(1)
        norm = (actor_grad.square().sum(1) + critic_squares).sqrt()
        coef = torch.clamp(constants.max_grad_norm / (norm + 1e-6), max=1.0).unsqueeze(1)
        actor_grad, critic_grad = actor_grad * coef, seed_flat(critic_blocks, seeds) * coef
    else:
        actor_grad = clip_grad_norms([actor_grad], constants.max_grad_norm)[0]
        critic_grad = seed_flat(seed_clip_critic_gradients(critic_blocks, critic_settings.max_grad_norm,
                                                           seeds), seeds)
    masked_adam_update_(actor, actor_grad, schedule[:, 0], schedule[:, 1], settings.actor_adam, active)
    masked_adam_update_(critics, critic_grad, schedule[:, 2], schedule[:, 3], critic_settings.adam,
                        active)
    return torch.cat([actor_losses, critic_losses], 1)


def seed_minibatch_updates_(mbs: torch.Tensor, schedules: torch.Tensor, *rest: Any) -> torch.Tensor:
    """:func:`seed_minibatch_update_` on ``k`` consecutive minibatches, ``mbs`` ``(S, k, B, F)``,
    ``schedules`` ``(k, S, 4)``: losses ``(k, S, 4)``."""
    return torch.stack([seed_minibatch_update_(mbs[:, j], schedules[j], *rest)
                        for j in range(mbs.shape[1])])


def run_seed_minibatches(steps: Callable[..., torch.Tensor], data: torch.Tensor, size: int,
                         schedule: torch.Tensor, k: int, *rest: Any) -> torch.Tensor:
    """:func:`~safecl.fast.steps.run_minibatches` for S seeds: one pass of ``steps``
    (:func:`seed_minibatch_updates_`) over the minibatches of ``data`` ``(S, N, F)`` in order, ``k``
    per call; returns each seed's losses summed over the steps in double precision, ``(S, 4)``,
    in the order the single-seed pass sums them."""
    seeds, width = data.shape[0], data.shape[2]
    sums = torch.zeros(0, dtype=torch.float64)
    done = 0
    for start, count, rows in minibatch_groups(data.shape[1], size, k):
        block = data[:, start : start + count * rows].view(seeds, count, rows, width)
        losses = steps(block, schedule[done : done + count], *rest).to(torch.float64).sum(0)
        sums = losses if done == 0 else sums + losses
        done += count
    return sums


def seed_actor_mean(theta: torch.Tensor, obs: torch.Tensor, actor_shapes: tuple) -> torch.Tensor:
    """The action means ``(S, N, A)`` of S seeds' flat actors ``(S, P_a)`` at their observations ``(S, N, obs_dim)``."""
    return stacked_mlp_forward(seed_views(theta, actor_shapes)[:-1], obs)[-1]


def seed_log_std(theta: torch.Tensor, actor_shapes: tuple) -> torch.Tensor:
    """The log-std ``(S, A)`` of S seeds' flat actors (a view of ``theta``)."""
    return seed_views(theta, actor_shapes)[-1]


def _stacked(states: Sequence[tuple[torch.Tensor, ...]], kind: type) -> Any:
    """Field by field, the S seeds' states stacked along a new leading axis (copies)."""
    return kind(*(torch.stack(parts) for parts in zip(*states)))


class SeedBatchNonFinite(FloatingPointError):
    """A non-finite loss in a seed batch's passes; ``seeds`` are the seeds whose losses were."""

    def __init__(self, message: str, seeds: Sequence[int]) -> None:
        super().__init__(f"{message} (seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))})")
        self.seeds = tuple(seeds)


class SeedBatch:
    """S :class:`~safecl.fast.ppo.FastPPO` agents that differ only in seed, their minibatch passes run as one.

    :meth:`minibatch_passes` is :meth:`FastPPO.minibatch_passes
    <safecl.fast.ppo.FastPPO.minibatch_passes>` for all S agents together: it stacks their flat
    states, runs the passes with one call per minibatch step for all seeds
    (:func:`seed_minibatch_updates_`), and writes each seed's state back into its agent's
    modules and optimisers, so that the agents go on (checkpoints, evaluation, a later
    single-seed update) as if each had updated alone. The agents must share their config but
    for the seed, and keep their critics in this process (``processes`` below 2: the batched
    step holds actors and critics together).
    """

    def __init__(self, agents: Sequence[FastPPO]) -> None:
        agents = list(agents)
        if not agents or not all(isinstance(agent, FastPPO) for agent in agents):
            raise ValueError("a seed batch takes one or more FastPPO agents (compute_backend 'fast' or 'compiled')")
        configs = [agent.cfg.replace(seed=agents[0].cfg.seed) for agent in agents]
        if any(cfg != configs[0] for cfg in configs):
            raise ValueError("the agents of a seed batch must differ in their seed only")
        if any(agent.critic_pair.remote for agent in agents):
            raise ValueError("a seed batch runs the critics in its own process: processes must be below 2")
        self.agents = agents
        self.compiled = agents[0].compiled
        self.unroll = UNROLL if self.compiled else 1
        self.steps = CompiledStep(seed_minibatch_updates_, self.compiled)

    def __len__(self) -> int:
        return len(self.agents)

    def update(self, batches: Sequence[RolloutBatch], progress: UpdateProgress) -> list[dict[str, float]]:
        """Every agent's :meth:`~safecl.agents.ppo.PPO.update` on its own batch, the passes run as one.

        Each agent's first half (:meth:`~safecl.agents.ppo.PPO.begin_update`: its learning rate,
        its advantage, its Lagrange multiplier's step), then :meth:`minibatch_passes` for all,
        then each agent's second half (:meth:`~safecl.agents.ppo.PPO.end_update`): per seed, the
        log values its own ``update`` returns."""
        with subnormals_flushed():
            begun = [agent.begin_update(batch, progress) for agent, batch in zip(self.agents, batches)]
            results = self.minibatch_passes(batches, [advantage for advantage, _ in begun], progress)
            return [agent.end_update(result, logs, progress)
                    for agent, result, (_, logs) in zip(self.agents, results, begun)]

    @torch.no_grad()
    def minibatch_passes(
        self, batches: Sequence[RolloutBatch], advantages: Sequence[torch.Tensor],
        progress: UpdateProgress,
    ) -> list[tuple[dict[str, float], int, int, float]]:
        """Every agent's :meth:`FastPPO.minibatch_passes <safecl.fast.ppo.FastPPO.minibatch_passes>`
        on its own batch and advantage, all at once: per seed (loss sums, steps, passes, last KL).

        Each pass, every seed still running draws its permutation from its own generator
        (``agent.generator``, as alone), all running seeds take the pass's minibatch steps
        together, and then each one's KL(old || new) over its whole batch is measured; a seed
        whose KL exceeds ``target_kl`` stops there (``active`` false for the later passes: its
        state is not touched, its generator not drawn from) and the passes end when no seed
        runs. A non-finite loss of any running seed fails the whole batch at the end of its pass,
        before anything is written back into the agents.
        """
        agents, seeds = self.agents, len(self.agents)
        if len(batches) != seeds or len(advantages) != seeds:
            raise ValueError(f"{seeds} agents need {seeds} batches and advantages")
        n = len(batches[0])
        if any(len(batch) != n for batch in batches):
            raise ValueError("the batches of a seed batch must have the same number of rows")
        cfg = agents[0].cfg
        size, per_pass = cfg.minibatch_size, -(-n // cfg.minibatch_size)
        count = cfg.update_iters * per_pass
        with subnormals_flushed():
            for agent, batch in zip(agents, batches):
                agent.flat_actor.adam.load()
                agent.critic_pair.begin(batch)
            settings = agents[0].step_settings()
            if any(agent.step_settings() != settings for agent in agents[1:]):
                raise ValueError("the agents of a seed batch must have the same step settings")
            schedule = torch.stack([
                torch.cat([a.flat_actor.adam.schedule(a.flat_actor.adam.lr(), count),
                           a.critic_pair.adam.schedule(a.critic_pair.adam.lr(), count)], 1)
                for a in agents], 1)
            ewc = _stacked([a.flat_actor.ewc_terms(a.ewc) for a in agents], EWCQuadratic)
            actor = _stacked([a.flat_actor.adam.state for a in agents], AdamState)
            critics = _stacked([a.critic_pair.adam.state for a in agents], AdamState)
            packed = [pack_minibatch_columns(b, adv) for b, adv in zip(batches, advantages)]
            obs = torch.stack([batch.obs for batch in batches])
            shapes = settings.actor_shapes
            old_mean = seed_actor_mean(actor.theta, obs, shapes)
            old_log_std = seed_log_std(actor.theta, shapes).clone().unsqueeze(1)

            sums = torch.zeros(seeds, 4, dtype=torch.float64)
            steps, passes, kl = [0] * seeds, [0] * seeds, [0.0] * seeds
            running = [True] * seeds
            for pass_index in range(1, cfg.update_iters + 1):
                active = torch.tensor(running)
                data = torch.stack([
                    packed[s][torch.randperm(n, generator=agents[s].generator)] if running[s] else packed[s]
                    for s in range(seeds)])
                rows = schedule[(pass_index - 1) * per_pass : pass_index * per_pass]
                pass_sums = run_seed_minibatches(self.steps, data, size, rows, self.unroll, active,
                                                 actor, critics, ewc, settings)
                sums = sums + torch.where(active.unsqueeze(1), pass_sums, 0.0)
                new_kl = gaussian_kl(old_mean, old_log_std, seed_actor_mean(actor.theta, obs, shapes),
                                     seed_log_std(actor.theta, shapes).unsqueeze(1)).mean(-1).tolist()
                failed = [s for s in range(seeds) if running[s] and not torch.isfinite(sums[s]).all()]
                if failed:
                    raise SeedBatchNonFinite(f"non-finite loss in pass {pass_index} at epoch "
                                             f"{progress.epoch}", [agents[s].cfg.seed for s in failed])
                for s in (s for s in range(seeds) if running[s]):
                    steps[s] += per_pass
                    passes[s] = pass_index
                    kl[s] = new_kl[s]
                    running[s] = not kl[s] > cfg.target_kl
                if not any(running):
                    break
            for s, agent in enumerate(agents):
                self._write_back(agent, AdamState(*(x[s] for x in actor)),
                                 AdamState(*(x[s] for x in critics)), steps[s])
        return [(dict(zip(LOSS_NAMES, sums[s].tolist())), steps[s], passes[s], kl[s])
                for s in range(seeds)]

    @staticmethod
    def _write_back(agent: FastPPO, actor: AdamState, critics: AdamState, steps: int) -> None:
        """One seed's rows into its agent's flat vectors, then into its modules and optimisers."""
        for flat, row in zip(agent.flat_actor.adam.state, actor):
            flat.copy_(row)
        agent.flat_actor.adam.step += steps
        agent.flat_actor.adam.store()
        for flat, row in zip(agent.critic_pair.adam.state, critics):
            flat.copy_(row)
        agent.critic_pair.end(fused_steps=steps)
