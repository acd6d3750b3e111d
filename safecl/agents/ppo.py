"""PPO with the clipped surrogate and KL early stopping (Schulman et al. 2017; spec §3).

Per epoch, up to ``update_iters`` passes over the data in minibatches of ``minibatch_size``;
each minibatch takes one Adam step of the actor on

    L_actor = -mean( min(rho A, clip(rho, 1 - eps, 1 + eps) A) ) + EWC penalty,
    rho = pi_theta(a|s) / pi_old(a|s),

and one step of each critic on its MSE + L2 loss, the gradients clipped per network or jointly
(``grad_clip``). After each pass the mean KL(old || new) over the
whole batch is measured and the passes stop once it exceeds ``target_kl``. The actor's learning
rate decays linearly to 0 over the run. Subclasses change the advantage ``A`` only
(:meth:`PPO.policy_advantage`): PPO-Lagrangian mixes in the cost advantage.

Which rows a minibatch step reads is one hook too (:meth:`PPO.minibatch_rows`): Replay PPO adds
rows of past epochs to each minibatch of the epoch's.

This is the reference, autograd and ``torch.optim`` per minibatch; the fast backend's
:class:`safecl.fast.ppo.FastPPO` computes the same passes (:meth:`PPO.minibatch_passes`) on flat
parameter vectors, and the tests hold the two together.
"""

from __future__ import annotations

from typing import Iterator

import torch
from torch import nn

from safecl import columns as C
from safecl.agents.base import Agent, UpdateProgress, clip_and_step, gaussian_kl
from safecl.agents.buffer import RolloutBatch
from safecl.agents.ewc import EWC
from safecl.agents.replay import Transitions
from safecl.config import TrainConfig


class PPO(Agent):
    def __init__(self, cfg: TrainConfig, obs_dim: int, act_dim: int, ewc: EWC | None = None) -> None:
        super().__init__(cfg, obs_dim, act_dim, ewc)
        self.actor_opt = torch.optim.Adam(self.model.actor.parameters(), lr=cfg.actor_lr)

    def policy_advantage(self, batch: RolloutBatch) -> tuple[torch.Tensor, dict[str, float]]:
        """The advantage the surrogate maximises, and any values to log: PPO uses A_r."""
        return batch.adv_r, {}

    def actor_learning_rate(self, progress: UpdateProgress) -> float:
        if not self.cfg.anneal_actor_lr:
            return self.cfg.actor_lr
        return self.cfg.actor_lr * (1.0 - progress.epoch / progress.total_epochs)

    def update(self, batch: RolloutBatch, progress: UpdateProgress) -> dict[str, float]:
        advantage, logs = self.begin_update(batch, progress)
        return self.end_update(self.minibatch_passes(batch, advantage, progress), logs, progress)

    def begin_update(self, batch: RolloutBatch,
                     progress: UpdateProgress) -> tuple[torch.Tensor, dict[str, float]]:
        """An update's first half: the epoch's actor learning rate, then the advantage the passes
        maximise (:meth:`policy_advantage`); returns it with the values to log. Split from
        :meth:`update` so that a batch of seeds (:class:`safecl.fast.seeds.SeedBatch`) runs
        every seed's passes in one call between the two halves."""
        lr = self.actor_learning_rate(progress)
        for group in self.actor_opt.param_groups:
            group["lr"] = lr
        advantage, logs = self.policy_advantage(batch)
        return advantage, {C.LR: lr, **logs}

    def end_update(self, passes: tuple[dict[str, float], int, int, float], logs: dict[str, float],
                   progress: UpdateProgress) -> dict[str, float]:
        """An update's second half: the log row of the passes' results (mean losses per step)."""
        sums, steps, passes_run, kl = passes
        if not all(map(lambda v: v == v and abs(v) != float("inf"), sums.values())):
            raise FloatingPointError(f"non-finite loss at epoch {progress.epoch}: {sums}")
        return {
            C.LOSS_ACTOR: sums["actor"] / steps,
            C.LOSS_EWC: sums["ewc"] / steps,
            C.LOSS_REWARD_CRITIC: sums["reward_critic"] / steps,
            C.LOSS_COST_CRITIC: sums["cost_critic"] / steps,
            C.KL: kl,
            C.STOP_ITER: float(passes_run),
            C.LR: logs[C.LR],
            C.POLICY_STD: self.model.actor.log_std.exp().mean().item(),
            **{k: v for k, v in logs.items() if k != C.LR},
        }

    def minibatch_rows(self, batch: RolloutBatch, advantage: torch.Tensor) -> Iterator[Transitions]:
        """One pass's minibatches, as the rows each step reads: the batch in a random order
        (one ``randperm`` of the agent's generator per pass, drawn as the pass starts), cut
        into ``minibatch_size`` rows, the last one shorter."""
        for idx in self.minibatches(len(batch), self.cfg.minibatch_size):
            yield Transitions(batch.obs[idx], batch.act[idx], batch.logp[idx], advantage[idx],
                              batch.ret_r[idx], batch.ret_c[idx])

    def minibatch_passes(
        self, batch: RolloutBatch, advantage: torch.Tensor, progress: UpdateProgress
    ) -> tuple[dict[str, float], int, int, float]:
        """The passes of minibatch steps, actor and critics: (loss sums, steps, passes, last KL).
        The KL of the early stop is the batch's, whatever rows the steps read."""
        cfg, actor = self.cfg, self.model.actor
        with torch.no_grad():
            old_mean, old_log_std = actor.mean(batch.obs), actor.log_std.clone()

        sums = {"actor": 0.0, "ewc": 0.0, "reward_critic": 0.0, "cost_critic": 0.0}
        steps, passes, kl = 0, 0, 0.0
        for passes in range(1, cfg.update_iters + 1):
            for rows in self.minibatch_rows(batch, advantage):
                ratio = torch.exp(actor.log_prob(rows.obs, rows.act) - rows.logp)
                adv = rows.adv
                clipped = torch.clamp(ratio, 1 - cfg.clip_ratio, 1 + cfg.clip_ratio) * adv
                surrogate = -torch.min(ratio * adv, clipped).mean()
                penalty = self.ewc_penalty()
                loss = surrogate + penalty
                if not torch.isfinite(loss):
                    raise FloatingPointError(f"non-finite actor loss {loss.item()} at epoch {progress.epoch}")
                self.actor_opt.zero_grad()
                loss.backward()
                loss_r, loss_c = self.critic_gradients_of(rows.obs, rows.ret_r, rows.ret_c)
                self.step_all_networks()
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

    def step_all_networks(self) -> None:
        """Clip the minibatch's gradients at ``max_grad_norm``, then step the actor and both critics.

        ``grad_clip="per-network"`` clips each of the three networks on its own norm;
        ``"joint"`` clips all three on the norm of their concatenated gradients, as the authors'
        code clips the gradient of one summed loss."""
        nets = (self.model.actor, self.model.reward_critic, self.model.cost_critic)
        optimizers = (self.actor_opt, self.reward_critic_opt, self.cost_critic_opt)
        if self.cfg.grad_clip != "joint":
            for net, optimizer in zip(nets, optimizers):
                clip_and_step(net, optimizer, self.cfg.max_grad_norm)
            return
        nn.utils.clip_grad_norm_([p for net in nets for p in net.parameters()], self.cfg.max_grad_norm)
        for optimizer in optimizers:
            optimizer.step()

    def state_dict(self) -> dict:
        return {**super().state_dict(), "actor_opt": self.actor_opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.actor_opt.load_state_dict(state["actor_opt"])
