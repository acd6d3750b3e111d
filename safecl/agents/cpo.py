"""Constrained Policy Optimisation (Achiam et al. 2017) and TRPO, its unconstrained special case.

Each epoch the actor takes one trust-region step. With the importance ratio
rho = pi_theta(a|s) / pi_{theta_k}(a|s), the surrogates at theta_k are

    L_r(theta) = mean( rho * A_r ) - EWC penalty(theta)      (penalty only for cpo-ewc)
    L_c(theta) = mean( rho * A_c )

and their gradients g = grad L_r, b = grad L_c. With c = J_c - d (the recent mean episode cost
minus the cost limit d), CPO maximises the linearised reward within the trust region
(1/2) x^T H x <= delta subject to the linearised constraint b^T x + c <= 0, in closed form through
its dual: :mod:`safecl.agents.cpo_dual` (the cases, lambda*, nu* and the step, as pure functions).

The step is then scaled back by a line search (alpha = 0.8^j, at most 15 trials, spec §3) until the
mean KL is at most delta, the cost surrogate rose by at most max(0, -c) = max(0, d - J_c), and, in
the feasible cases (2, 3, 4), the reward surrogate did not get worse; if no trial passes the actor
keeps its parameters. The infeasible cases (0, 1) must reduce the cost first and may have to give up
reward to do so (when g and b point the same way every cost-reducing step lowers L_r), so they skip
the reward check, as SafePO's ``optim_case > 1`` condition does. Both critics are then fitted by
Adam (lr 1e-3, minibatch 128, 10 passes).

:class:`TRPO` is the same agent without the constraint: its one overridden hook
(:meth:`CPO.constraint_value`) reports no constraint, so every step is the natural step (case 4)
with a KL and reward-improvement line search.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import torch

from safecl import columns as C
from safecl.agents.base import Agent, UpdateProgress, gaussian_kl
from safecl.agents.buffer import RolloutBatch
from safecl.agents.ewc import EWC
from safecl.agents.trust_region import (
    LineSearchResult,
    backtracking_line_search,
    conjugate_gradient,
    fisher_vector_product,
    flat_grad,
    flat_params,
    set_flat_params,
)
from safecl.agents.cpo_dual import (
    CASE_FEASIBLE_DUAL,
    DualSolution,
    cpo_step,
    natural_step_dual,
    solve_cpo_dual,
)
from safecl.config import TrainConfig

@dataclass(frozen=True)
class _Trial:
    """One candidate of the line search: its KL to pi_k and its surrogate changes."""

    kl: float
    reward_change: float
    cost_change: float


@dataclass(frozen=True)
class _Direction:
    """The epoch's proposed actor step, with what the line search and the log need of it."""

    theta_old: torch.Tensor
    old_mean: torch.Tensor
    old_log_std: torch.Tensor
    logp_old: torch.Tensor
    l_r_old: float
    l_c_old: float
    c: float | None
    solution: DualSolution
    step: torch.Tensor
    xhx: float


class CPO(Agent):
    """CPO on the shared actor-critic: one closed-form trust-region step of the actor per epoch."""

    def __init__(self, cfg: TrainConfig, obs_dim: int, act_dim: int, ewc: EWC | None = None) -> None:
        super().__init__(cfg, obs_dim, act_dim, ewc, critic_lr=cfg.trust_region_critic_lr)

    # --- the one hook TRPO overrides --------------------------------------------------------------
    def constraint_value(self, batch: RolloutBatch) -> float | None:
        """c = J_c - d, the constraint's current value; ``None`` means unconstrained (TRPO)."""
        c = float(batch.mean_episode_cost) - self.cfg.cost_limit
        if not math.isfinite(c):
            raise FloatingPointError(f"non-finite mean episode cost {batch.mean_episode_cost}")
        return c

    # --- pieces -----------------------------------------------------------------------------------
    def surrogates(
        self, batch: RolloutBatch, logp_old: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(L_r including the EWC penalty, L_c, mean(rho A_r) alone, the EWC penalty)."""
        ratio = torch.exp(self.model.actor.log_prob(batch.obs, batch.act) - logp_old)
        reward = (ratio * batch.adv_r).mean()
        cost = (ratio * batch.adv_c).mean()
        penalty = self.ewc_penalty()
        return reward - penalty, cost, reward, penalty

    @property
    def kl_scale(self) -> float:
        """1/A for the authors' per-dimension mean KL, 1 for the summed KL
        (:attr:`~safecl.config.TrainConfig.trust_region_kl_reduction`)."""
        if self.cfg.trust_region_kl_reduction == "mean":
            return 1.0 / self.model.actor.log_std.numel()
        return 1.0

    def mean_kl(self, obs: torch.Tensor, old_mean: torch.Tensor, old_log_std: torch.Tensor) -> torch.Tensor:
        """KLbar of the trust region: the batch mean of KL(old || new), summed over action
        dimensions and scaled by :attr:`kl_scale` (so, for ``"mean"``, the mean over all N x A
        entries of the per-dimension KL)."""
        actor = self.model.actor
        kl = gaussian_kl(old_mean, old_log_std, actor.mean(obs), actor.log_std).mean()
        return kl * self.kl_scale

    def fisher_product(
        self, batch: RolloutBatch, old_mean: torch.Tensor, old_log_std: torch.Tensor
    ) -> Callable[[torch.Tensor], torch.Tensor]:
        """v -> (H + damping I) v at the current parameters, H the Hessian of :meth:`mean_kl`,
        by double back-propagation (:func:`~safecl.agents.trust_region.fisher_vector_product`)."""
        return fisher_vector_product(self.mean_kl(batch.obs, old_mean, old_log_std),
                                     self.model.actor.parameters(), self.cfg.cg_damping)

    def update_critics(self, batch: RolloutBatch) -> tuple[list[float], int]:
        """Both critics' Adam passes (spec §3): the sums of their losses over the steps, and the
        number of steps."""
        sums, steps = [0.0, 0.0], 0
        for _ in range(self.cfg.trust_region_critic_iters):
            for idx in self.minibatches(len(batch), self.cfg.trust_region_critic_minibatch):
                loss_r, loss_c = self.critic_step(batch, idx)
                sums[0] += loss_r
                sums[1] += loss_c
                steps += 1
        return sums, steps

    def update(self, batch: RolloutBatch, progress: UpdateProgress) -> dict[str, float]:
        direction = self.propose_step(batch, progress.epoch)
        result = self.line_search(batch, direction)
        with torch.no_grad():
            _, _, reward_surrogate, penalty = self.surrogates(batch, direction.logp_old)
        # Critics: Adam, minibatch 128, 10 passes (spec §3).
        sums, steps = self.update_critics(batch)
        trial = result.stats if result.stats is not None else _Trial(0.0, 0.0, 0.0)
        solution, step = direction.solution, direction.step
        logs = {
            C.LOSS_ACTOR: -reward_surrogate.item(),
            C.LOSS_EWC: penalty.item(),
            C.LOSS_REWARD_CRITIC: sums[0] / steps,
            C.LOSS_COST_CRITIC: sums[1] / steps,
            C.KL: trial.kl,
            C.STOP_ITER: 1.0,
            C.LR: 0.0,
            C.POLICY_STD: self.model.actor.log_std.exp().mean().item(),
            C.CPO_CASE: float(solution.case),
            C.CPO_ACCEPTANCE_STEP: result.step_fraction,
            C.CPO_LAMBDA: solution.lam,
            C.CPO_NU: solution.nu,
            C.CPO_REWARD_SURROGATE_CHANGE: trial.reward_change,
            C.CPO_COST_SURROGATE_CHANGE: trial.cost_change,
            C.CPO_XHX: direction.xhx,
            C.CPO_FINAL_STEP_NORM: (result.step_fraction * step).norm().item(),
        }
        bad = {k: v for k, v in logs.items() if not math.isfinite(v)}
        if bad:
            raise FloatingPointError(f"non-finite values at epoch {progress.epoch}: {bad}")
        return logs

    def propose_step(self, batch: RolloutBatch, epoch: int) -> _Direction:
        """The full step of the epoch: surrogate gradients g and b at theta_k, the natural
        directions H^-1 g and H^-1 b by conjugate gradients, and the dual's step (eq. 12)."""
        cfg, actor = self.cfg, self.model.actor
        params = list(actor.parameters())
        theta_old = flat_params(actor)
        c = self.constraint_value(batch)
        with torch.no_grad():
            old_mean, old_log_std = actor.mean(batch.obs), actor.log_std.detach().clone()
            # pi_{theta_k} at the current parameters, so that rho = 1 exactly at theta_k.
            logp_old = actor.log_prob(batch.obs, batch.act)

        l_r, l_c, _, _ = self.surrogates(batch, logp_old)
        g = flat_grad(l_r, params, retain_graph=True)
        b = flat_grad(l_c, params)
        l_r_old, l_c_old = l_r.item(), l_c.item()
        if not (math.isfinite(l_r_old) and math.isfinite(l_c_old)):
            raise FloatingPointError(f"non-finite surrogates at epoch {epoch}: {l_r_old}, {l_c_old}")

        fvp = self.fisher_product(batch, old_mean, old_log_std)
        hinv_g = conjugate_gradient(fvp, g, cfg.cg_iters)
        q = (g @ hinv_g).item()
        if c is None:
            hinv_b = torch.zeros_like(g)
            solution = natural_step_dual(q, cfg.trust_region_kl)
        else:
            hinv_b = conjugate_gradient(fvp, b, cfg.cg_iters)
            solution = solve_cpo_dual(
                q, (g @ hinv_b).item(), (b @ hinv_b).item(), c, cfg.trust_region_kl, (b @ b).item()
            )
        step = cpo_step(solution, hinv_g, hinv_b)
        if not torch.isfinite(step).all():
            raise FloatingPointError(f"non-finite CPO step at epoch {epoch} ({solution})")
        xhx = (step @ fvp(step)).item()
        return _Direction(theta_old, old_mean, old_log_std, logp_old, l_r_old, l_c_old, c,
                          solution, step, xhx)

    def line_search(self, batch: RolloutBatch, d: _Direction) -> LineSearchResult[_Trial]:
        """Backtrack along the step until the candidate keeps KL <= delta, improves the reward
        surrogate (where the dual was feasible) and keeps the cost surrogate within the
        allowance max(0, -c); restore theta_k when none does."""
        cfg, actor = self.cfg, self.model.actor
        delta = cfg.trust_region_kl
        cost_allowance = None if d.c is None else max(0.0, -d.c)
        check_reward = d.solution.case >= CASE_FEASIBLE_DUAL

        def evaluate(alpha: float) -> _Trial:
            set_flat_params(actor, d.theta_old + alpha * d.step)
            with torch.no_grad():
                new_r, new_c, _, _ = self.surrogates(batch, d.logp_old)
                kl = self.mean_kl(batch.obs, d.old_mean, d.old_log_std)
            return _Trial(kl.item(), new_r.item() - d.l_r_old, new_c.item() - d.l_c_old)

        def accept(t: _Trial) -> bool:
            if not (math.isfinite(t.kl) and math.isfinite(t.reward_change) and math.isfinite(t.cost_change)):
                return False
            if t.kl > delta:
                return False
            if check_reward and t.reward_change < 0:
                return False
            return cost_allowance is None or t.cost_change <= cost_allowance

        result = backtracking_line_search(evaluate, accept, cfg.line_search_steps, cfg.line_search_fraction)
        if not result.accepted:
            set_flat_params(actor, d.theta_old)
        return result


class TRPO(CPO):
    """TRPO (Schulman et al. 2015): CPO without the constraint; every step is the natural step."""

    def constraint_value(self, batch: RolloutBatch) -> float | None:
        return None
