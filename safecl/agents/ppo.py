"""PPO with the clipped surrogate and KL early stopping (Schulman et al. 2017; spec §3).

Per epoch, up to ``update_iters`` passes over the data in minibatches of ``minibatch_size``;
each minibatch takes one Adam step of the actor on

    L_actor = -mean( min(rho A, clip(rho, 1 - eps, 1 + eps) A) ) + EWC penalty,
    rho = pi_theta(a|s) / pi_old(a|s),

and one step of each critic on its MSE + L2 loss. After each pass the mean KL(old || new) over the
whole batch is measured and the passes stop once it exceeds ``target_kl``. The actor's learning
rate decays linearly to 0 over the run. Subclasses change the advantage ``A`` only
(:meth:`PPO.policy_advantage`): PPO-Lagrangian mixes in the cost advantage.

Two implementations of the same update: :meth:`PPO.update_plain`, the reference (autograd and
``torch.optim`` per minibatch), and, with ``TrainConfig.compute_backend``, :meth:`PPO.update_fast`,
which runs each minibatch as one function on flat parameter vectors with the gradients written
out (:func:`ppo_minibatch_update_`), optionally compiled (``torch.compile``), the critics'
half optionally in a second process. The tests hold the two together.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from safecl.agents.base import (
    UNROLL,
    Agent,
    CompiledStep,
    FlatAdam,
    UpdateProgress,
    adam_update_,
    clip_and_step,
    clip_grad_norms,
    critic_pair_update_,
    gaussian_kl,
    run_minibatches,
)
from safecl.agents.buffer import RolloutBatch
from safecl.agents.ewc import EWC
from safecl.agents.networks import (
    FlatLayout,
    GaussianActor,
    StackedMLP,
    linear_layers,
    stacked_mlp_backward,
    stacked_mlp_forward,
    unflatten,
)
from safecl.config import TrainConfig

LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


class PPO(Agent):
    def __init__(self, cfg: TrainConfig, obs_dim: int, act_dim: int, ewc: EWC | None = None) -> None:
        super().__init__(cfg, obs_dim, act_dim, ewc)
        self.actor_opt = torch.optim.Adam(self.model.actor.parameters(), lr=cfg.actor_lr)
        self.flat_actor = (
            FlatActor(self.model.actor, self.actor_opt) if cfg.compute_backend is not None else None
        )
        compiled = cfg.compute_backend == "compiled"
        self.unroll = UNROLL if compiled else 1
        self.fast_steps = CompiledStep(ppo_minibatch_updates_, compiled)
        self.actor_steps = CompiledStep(ppo_actor_updates_, compiled)

    def policy_advantage(self, batch: RolloutBatch) -> tuple[torch.Tensor, dict[str, float]]:
        """The advantage the surrogate maximises, and any values to log: PPO uses A_r."""
        return batch.adv_r, {}

    def actor_learning_rate(self, progress: UpdateProgress) -> float:
        if not self.cfg.anneal_actor_lr:
            return self.cfg.actor_lr
        return self.cfg.actor_lr * (1.0 - progress.epoch / progress.total_epochs)

    def update(self, batch: RolloutBatch, progress: UpdateProgress) -> dict[str, float]:
        lr = self.actor_learning_rate(progress)
        for group in self.actor_opt.param_groups:
            group["lr"] = lr
        advantage, logs = self.policy_advantage(batch)
        if self.flat_actor is None:
            sums, steps, passes, kl = self.update_plain(batch, advantage, progress)
        else:
            sums, steps, passes, kl = self.update_fast(batch, advantage, progress)
        if not all(map(lambda v: v == v and abs(v) != float("inf"), sums.values())):
            raise FloatingPointError(f"non-finite loss at epoch {progress.epoch}: {sums}")
        return {
            "Loss/Loss_actor": sums["actor"] / steps,
            "Loss/Loss_ewc": sums["ewc"] / steps,
            "Loss/Loss_reward_critic": sums["reward_critic"] / steps,
            "Loss/Loss_cost_critic": sums["cost_critic"] / steps,
            "Train/KL": kl,
            "Train/StopIter": float(passes),
            "Train/LR": lr,
            "Train/PolicyStd": self.model.actor.log_std.exp().mean().item(),
            **logs,
        }

    def update_plain(
        self, batch: RolloutBatch, advantage: torch.Tensor, progress: UpdateProgress
    ) -> tuple[dict[str, float], int, int, float]:
        """The reference update: (loss sums, minibatch steps, passes, last KL)."""
        cfg, actor = self.cfg, self.model.actor
        with torch.no_grad():
            old_mean, old_log_std = actor.mean(batch.obs), actor.log_std.clone()

        sums = {"actor": 0.0, "ewc": 0.0, "reward_critic": 0.0, "cost_critic": 0.0}
        steps, passes, kl = 0, 0, 0.0
        for passes in range(1, cfg.update_iters + 1):
            for idx in self.minibatches(len(batch), cfg.minibatch_size):
                ratio = torch.exp(actor.log_prob(batch.obs[idx], batch.act[idx]) - batch.logp[idx])
                adv = advantage[idx]
                clipped = torch.clamp(ratio, 1 - cfg.clip_ratio, 1 + cfg.clip_ratio) * adv
                surrogate = -torch.min(ratio * adv, clipped).mean()
                penalty = self.ewc_penalty()
                loss = surrogate + penalty
                if not torch.isfinite(loss):
                    raise FloatingPointError(f"non-finite actor loss {loss.item()} at epoch {progress.epoch}")
                self.actor_opt.zero_grad()
                loss.backward()
                clip_and_step(actor, self.actor_opt, cfg.max_grad_norm)
                loss_r, loss_c = self.critic_step(batch, idx)
                sums["actor"] += surrogate.item()
                sums["ewc"] += penalty.item()
                sums["reward_critic"] += loss_r
                sums["cost_critic"] += loss_c
                steps += 1
            with torch.no_grad():
                kl = gaussian_kl(old_mean, old_log_std, actor.mean(batch.obs), actor.log_std).mean().item()
            if kl > cfg.target_kl:
                break
        return sums, steps, passes, kl

    @torch.no_grad()
    def update_fast(
        self, batch: RolloutBatch, advantage: torch.Tensor, progress: UpdateProgress
    ) -> tuple[dict[str, float], int, int, float]:
        """:meth:`update_plain` on flat vectors: :func:`ppo_minibatch_update_` per minibatch.

        The same minibatches (the same ``randperm`` draws, taken as contiguous slices of the
        batch permuted once per pass), the same Adam steps and clipping, the same KL early stop;
        the losses are summed in double precision as the plain loop sums them. Compiled, each
        call runs :data:`~safecl.agents.base.UNROLL` minibatch steps in order. With a second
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
        weight, anchor, const = actor.ewc_terms(self.ewc)
        packed = torch.cat([batch.obs, batch.act, batch.logp[:, None], advantage[:, None],
                            batch.ret_r[:, None], batch.ret_c[:, None]], 1)
        dims = (batch.obs.shape[1], batch.act.shape[1])
        consts = (cfg.clip_ratio, cfg.max_grad_norm, cfg.critic_l2,
                  self.ewc.strength if self.ewc is not None else 0.0)
        adam_settings = (actor.adam.betas, actor.adam.eps, critics.adam.betas, critics.adam.eps)
        actor_state = (actor.adam.theta, actor.adam.exp_avg, actor.adam.exp_avg_sq)
        critic_state = (critics.adam.theta, critics.adam.exp_avg, critics.adam.exp_avg_sq)
        old_mean, old_log_std = actor.mean(batch.obs), actor.log_std().clone()

        sums = torch.zeros(4, dtype=torch.float64)
        steps, passes, kl = 0, 0, 0.0
        for passes in range(1, cfg.update_iters + 1):
            perm = torch.randperm(n, generator=self.generator)
            data, rows = packed[perm], schedule[steps : steps + per_pass]
            if critics.remote:  # the critics' pass runs in the other process meanwhile
                critics.run_pass(perm, size, rows[:, 2:])
                sums[:2] += run_minibatches(
                    self.actor_steps, data, size, rows, self.unroll, actor_state, weight, anchor,
                    const, dims, actor.layout.shapes, consts, adam_settings[:2])
            else:
                sums += run_minibatches(
                    self.fast_steps, data, size, rows, self.unroll, actor_state, critic_state,
                    weight, anchor, const, dims, actor.layout.shapes, critics.net.layout.shapes,
                    consts, adam_settings)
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
        names = ("actor", "ewc", "reward_critic", "cost_critic")
        return dict(zip(names, sums.tolist())), steps, passes, kl

    def state_dict(self) -> dict:
        return {**super().state_dict(), "actor_opt": self.actor_opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.actor_opt.load_state_dict(state["actor_opt"])


class FlatActor:
    """The Gaussian actor as one flat vector (mean MLP as a :class:`StackedMLP` with k = 1, then
    log_std) with its Adam state, for the fast path."""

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

    def ewc_terms(self, ewc: EWC | None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The EWC penalty as lambda * sum_i w_i (theta_i - m_i)^2 + c on the flat layout.

        (w, m, c) from :meth:`EWC.quadratic`; all zero without EWC or before the first task ends.
        """
        weight, anchor = torch.zeros(self.layout.size), torch.zeros(self.layout.size)
        if ewc is None or not ewc.memory:
            return weight, anchor, torch.zeros(())
        w, m, const = ewc.quadratic()
        for (_, _, index, net), name in zip(self.adam.slots, self.names):
            self.layout.views(weight)[index][net].copy_(w[name])
            self.layout.views(anchor)[index][net].copy_(m[name])
        return weight, anchor, torch.tensor(ewc.strength * const, dtype=torch.float32)


def ppo_actor_update_(
    mb: torch.Tensor,
    schedule: torch.Tensor,
    actor: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    ewc_weight: torch.Tensor,
    ewc_anchor: torch.Tensor,
    ewc_const: torch.Tensor,
    dims: tuple[int, int],
    actor_shapes: tuple,
    consts: tuple[float, float, float, float],
    adam_settings: tuple,
) -> torch.Tensor:
    """The actor's half of a PPO minibatch step on flat vectors; returns (surrogate, EWC penalty).

    ``mb`` packs the minibatch's columns: observation, action, log pi_old, advantage (and the
    critics' returns, unused here). ``actor`` is (parameters, exp_avg, exp_avg_sq), updated in
    place; ``schedule`` starts with the actor's Adam scalars (:meth:`FlatAdam.schedule`).

    The gradient, written out: with r = exp(log pi - log pi_old), the surrogate
    -mean(min(r A, clip(r) A)) has d/d log pi = -r A / B except where the clip is active
    (r > 1 + eps with A > 0, or r < 1 - eps with A < 0), where it is 0 (autograd's rule for min
    and clamp gives the same, ties included). For log pi = sum_j -(a_j - mu_j)^2 / (2 s_j^2)
    - log s_j - log sqrt(2 pi): d/d mu_j = (a_j - mu_j) / s_j^2 and d/d log s_j
    = (a_j - mu_j)^2 / s_j^2 - 1. The EWC penalty lambda sum w (theta - m)^2 + c adds
    2 lambda w (theta - m). Then the gradient-norm clip and Adam, as on the plain path.
    """
    obs_dim, act_dim = dims
    clip_ratio, max_grad_norm, _, ewc_lambda = consts
    betas, eps = adam_settings[:2]
    obs, act = mb[:, :obs_dim], mb[:, obs_dim : obs_dim + act_dim]
    logp_old, adv = mb[:, obs_dim + act_dim], mb[:, obs_dim + act_dim + 1]
    theta = actor[0]

    params = unflatten(theta, actor_shapes)
    acts = stacked_mlp_forward(params[:-1], obs)
    mean, std = acts[-1][0], params[-1][0].exp()
    var = std**2
    diff = act - mean
    logp = (-(diff**2) / (2 * var) - std.log() - LOG_SQRT_2PI).sum(-1)
    ratio = torch.exp(logp - logp_old)
    clipped = torch.clamp(ratio, 1 - clip_ratio, 1 + clip_ratio) * adv
    surrogate = -torch.min(ratio * adv, clipped).mean()
    clip_active = ((ratio > 1 + clip_ratio) & (adv > 0)) | ((ratio < 1 - clip_ratio) & (adv < 0))
    d_logp = torch.where(clip_active, 0.0, -(ratio * adv) / obs.shape[0]).unsqueeze(1)
    d_log_std = (d_logp * (diff**2 / var - 1)).sum(0)
    grads = stacked_mlp_backward(params[:-1], acts, (d_logp * diff / var).unsqueeze(0))
    offset = theta - ewc_anchor
    penalty = ewc_lambda * (ewc_weight * offset * offset).sum() + ewc_const
    grad = torch.cat([*(g.reshape(-1) for g in grads), d_log_std]) + (2 * ewc_lambda) * ewc_weight * offset
    grad = clip_grad_norms([grad.unsqueeze(0)], max_grad_norm)[0][0]
    adam_update_(theta, grad, actor[1], actor[2], schedule[0], schedule[1], betas, eps)
    return torch.stack([surrogate, penalty])


def ppo_minibatch_update_(
    mb: torch.Tensor,
    schedule: torch.Tensor,
    actor: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    critics: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    ewc_weight: torch.Tensor,
    ewc_anchor: torch.Tensor,
    ewc_const: torch.Tensor,
    dims: tuple[int, int],
    actor_shapes: tuple,
    critic_shapes: tuple,
    consts: tuple[float, float, float, float],
    adam_settings: tuple,
) -> torch.Tensor:
    """A whole PPO minibatch step: :func:`ppo_actor_update_`, then both critics'
    (:func:`~safecl.agents.base.critic_pair_update_`, on the returns in ``mb``'s last two
    columns); returns (surrogate, EWC penalty, reward critic loss, cost critic loss)."""
    obs_dim, act_dim = dims
    _, max_grad_norm, critic_l2, _ = consts
    actor_losses = ppo_actor_update_(mb, schedule, actor, ewc_weight, ewc_anchor, ewc_const, dims,
                                     actor_shapes, consts, adam_settings)
    critic_losses = critic_pair_update_(
        *critics, mb[:, :obs_dim], mb[:, obs_dim + act_dim + 2 :].t(), schedule[2:], critic_shapes,
        critic_l2, max_grad_norm, adam_settings[2], adam_settings[3])
    return torch.cat([actor_losses, critic_losses])


def ppo_actor_updates_(mbs: torch.Tensor, schedules: torch.Tensor, *rest: Any) -> torch.Tensor:
    """:func:`ppo_actor_update_` on ``k`` consecutive minibatches ``(k, B, F)``: ``(k, 2)``."""
    return torch.stack([ppo_actor_update_(mbs[j], schedules[j], *rest) for j in range(mbs.shape[0])])


def ppo_minibatch_updates_(mbs: torch.Tensor, schedules: torch.Tensor, *rest: Any) -> torch.Tensor:
    """:func:`ppo_minibatch_update_` on ``k`` consecutive minibatches ``(k, B, F)``: ``(k, 4)``."""
    return torch.stack([ppo_minibatch_update_(mbs[j], schedules[j], *rest)
                        for j in range(mbs.shape[0])])
