"""Constrained Policy Optimisation (Achiam et al. 2017) and TRPO, its unconstrained special case.

Each epoch the actor takes one trust-region step. With the importance ratio
rho = pi_theta(a|s) / pi_{theta_k}(a|s), the surrogates at theta_k are

    L_r(theta) = mean( rho * A_r ) - EWC penalty(theta)      (penalty only for cpo-ewc)
    L_c(theta) = mean( rho * A_c )

and their gradients g = grad L_r, b = grad L_c. With H the (damped) Fisher of the mean KL (the
per-sample KL summed over action dimensions, divided by A under the authors' ``"mean"``
reduction, see :attr:`CPO.kl_scale`),
c = J_c - d (the recent mean episode cost minus the cost limit d) and x = theta - theta_k, CPO
solves the linear-quadratic approximation

    max_x  g^T x    s.t.   b^T x + c <= 0,    (1/2) x^T H x <= delta                          (P)

in closed form through its dual (Achiam et al. 2017, sec. 6 and appendix 10.2). Only four scalars
enter, from two conjugate-gradient solves H^-1 g and H^-1 b:

    q = g^T H^-1 g,   r = g^T H^-1 b,   s = b^T H^-1 b,
    A = q - r^2 / s (>= 0),   B = 2 delta - c^2 / s.

B <= 0 means the constraint boundary b^T x + c = 0 lies outside the trust region (or touches it),
so the trust region is either entirely feasible (c < 0) or has at most one feasible point
(c >= 0). The cases, numbered as in SafePO:

=====  ==========================  ==========================================================
case   when                        step Delta
=====  ==========================  ==========================================================
0      c >= 0 and B <= 0           infeasible, no feasible point in the trust region: recover
                                   along the cost gradient, Delta = -sqrt(2 delta / s) H^-1 b
1      c >= 0 and B > 0            infeasible now but the trust region reaches the feasible
                                   set: dual step (below), which lands on the boundary
2      c < 0 and B > 0             feasible, the constraint may be active: dual step
3      c < 0 and B <= 0            feasible and the whole trust region is: TRPO step
4      b ~ 0 (b^T b <= 1e-8)       no cost gradient, the constraint cannot be steered: TRPO step
=====  ==========================  ==========================================================

TRPO step (cases 3, 4): Delta = sqrt(2 delta / q) H^-1 g, i.e. lambda* = sqrt(q / (2 delta)), nu* = 0.

Dual step (cases 1, 2). The dual of (P), to be minimised over lambda > 0, nu >= 0, is

    D(lambda, nu) = (q - 2 nu r + nu^2 s) / (2 lambda) - nu c + lambda delta,
    x*(lambda, nu) = (1 / lambda) H^-1 (g - nu b).

For fixed lambda the best nu is nu*(lambda) = max(0, (lambda c + r) / s). (Written with g the
gradient of an objective to *minimise*, as in the paper's appendix, r changes sign and this reads
(lambda c - r) / s; here g is the ascent direction.) Splitting lambda >= 0
into Lambda_a = {lambda c + r > 0} (constraint active, nu* > 0) and Lambda_b = {lambda c + r <= 0}
(nu* = 0), the dual objective f = -D is there

    f_a(lambda) = (r^2 / s - q) / (2 lambda) + (lambda / 2) (c^2 / s - 2 delta) + r c / s,
    f_b(lambda) = -(q / lambda + 2 lambda delta) / 2,

maximised without constraints at lambda_a = sqrt(A / B) and lambda_b = sqrt(q / (2 delta)). Since
-f is convex in lambda, projecting each maximiser onto its interval and keeping the better of the two
gives lambda*; then nu* = max(0, (lambda* c + r) / s) and Delta = (1 / lambda*)(H^-1 g - nu* H^-1 b).

Numerically, A is floored at 1e-4 q: when g is (nearly) parallel to b, rounding in q, r, s would
otherwise drive lambda* to ~0 and blow the rounding noise in H^-1 g - (r/s) H^-1 b up by 1/lambda*.
For exactly parallel g and b the step does not depend on lambda* (it is -(c/s) H^-1 b, onto the
constraint boundary); otherwise the floor costs at most a relative sqrt(1e-4) = 1% of the
first-order improvement.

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
    backtracking_line_search,
    conjugate_gradient,
    fisher_vector_product,
    flat_grad,
    flat_params,
    set_flat_params,
)
from safecl.config import TrainConfig

CASE_RECOVERY = 0
"""Infeasible, and no feasible point in the trust region: step down the cost gradient."""
CASE_INFEASIBLE_DUAL = 1
"""Infeasible now, but the trust region meets the feasible set: dual step."""
CASE_FEASIBLE_DUAL = 2
"""Feasible, the constraint boundary crosses the trust region: dual step."""
CASE_FEASIBLE_INACTIVE = 3
"""Feasible, and the whole trust region is feasible: TRPO step."""
CASE_NO_COST_GRADIENT = 4
"""b ~ 0: the cost cannot be steered; TRPO step."""

COST_GRAD_TOL = 1e-8
"""b^T b at or below this counts as no cost gradient (case 4)."""
A_REL_FLOOR = 1e-4
"""A = q - r^2/s is floored at this fraction of q (see :func:`solve_cpo_dual`)."""
_EPS = 1e-8


@dataclass(frozen=True)
class DualSolution:
    """The solution of CPO's dual: its case (0-4, see the module docstring), lambda* and nu*.

    In the recovery case (0) there is no lambda (reported as 0) and ``nu`` is the recovery step
    length sqrt(2 delta / s) along -H^-1 b.
    """

    case: int
    lam: float
    nu: float


def natural_step_dual(q: float, delta: float, case: int = CASE_NO_COST_GRADIENT) -> DualSolution:
    """The unconstrained (TRPO) solution: lambda* = sqrt(q / (2 delta)), nu* = 0."""
    return DualSolution(case, math.sqrt(max(q, 0.0) / (2.0 * delta)), 0.0)


def _project(value: float, lo: float, hi: float) -> float:
    return min(max(value, lo), hi)


def solve_cpo_dual(
    q: float, r: float, s: float, c: float, delta: float, cost_grad_sq: float | None = None
) -> DualSolution:
    """Solve CPO's dual in closed form (module docstring; Achiam et al. 2017, appendix 10.2).

    ``q, r, s`` are g^T H^-1 g, g^T H^-1 b, b^T H^-1 b; ``c = J_c - d``; ``delta`` the KL radius.
    ``cost_grad_sq`` is b^T b, which decides the degenerate no-cost-gradient case (4): b^T b or s
    at most 1e-8 (``s`` alone when ``cost_grad_sq`` is not given).
    """
    values = {"q": q, "r": r, "s": s, "c": c, "delta": delta}
    bad = {k: v for k, v in values.items() if not math.isfinite(v)}
    if bad:
        raise FloatingPointError(f"non-finite CPO dual inputs {bad}")
    if (s if cost_grad_sq is None else cost_grad_sq) <= COST_GRAD_TOL or s <= COST_GRAD_TOL:
        return natural_step_dual(q, delta, CASE_NO_COST_GRADIENT)

    big_b = 2.0 * delta - c * c / s
    if c >= 0 and big_b <= 0:
        return DualSolution(CASE_RECOVERY, 0.0, math.sqrt(2.0 * delta / s))
    if c < 0 and big_b <= 0:
        return natural_step_dual(q, delta, CASE_FEASIBLE_INACTIVE)
    case = CASE_INFEASIBLE_DUAL if c >= 0 else CASE_FEASIBLE_DUAL

    # A >= 0 by Cauchy-Schwarz; its floor keeps 1/lambda* bounded when g is (numerically) parallel
    # to b, where rounding in q, r, s would otherwise make lambda* ~ 0 and amplify noise.
    big_a = max(q - r * r / s, A_REL_FLOOR * q)
    inf = math.inf
    # Lambda_a = {lambda >= 0 : lambda c + r > 0}, Lambda_b = its complement in [0, inf).
    if c > 0:
        edge = max(0.0, -r / c)
        interval_a, interval_b = (edge, inf), (0.0, edge)
    elif c < 0:
        edge = max(0.0, -r / c)
        interval_a = (0.0, edge) if edge > 0 else None
        interval_b = (edge, inf)
    else:  # c == 0: the sign of r alone decides
        interval_a, interval_b = ((0.0, inf), None) if r > 0 else (None, (0.0, inf))

    def f_a(lam: float) -> float:
        return -big_a / (2 * lam) - lam * big_b / 2 + r * c / s

    def f_b(lam: float) -> float:
        return -(q / lam + 2 * lam * delta) / 2

    candidates: list[tuple[float, float]] = []
    if interval_a is not None:
        lam_a = math.sqrt(big_a / big_b)
        lam = max(_project(lam_a, *interval_a), _EPS)
        candidates.append((f_a(lam), lam))
    if interval_b is not None:
        lam_b = math.sqrt(max(q, 0.0) / (2 * delta))
        lam = max(_project(lam_b, *interval_b), _EPS)
        candidates.append((f_b(lam), lam))
    _, lam_star = max(candidates)
    nu_star = max(0.0, (lam_star * c + r) / s)
    return DualSolution(case, lam_star, nu_star)


def cpo_step(solution: DualSolution, hinv_g: torch.Tensor, hinv_b: torch.Tensor) -> torch.Tensor:
    """The full step Delta of a dual solution, from x_g = H^-1 g and x_b = H^-1 b.

    Recovery (case 0): Delta = -nu x_b with nu = sqrt(2 delta / s). Otherwise
    Delta = (x_g - nu* x_b) / lambda*, which for nu* = 0 is the TRPO step sqrt(2 delta / q) x_g.
    A zero lambda* outside recovery means q = 0 (no reward gradient): the step is then zero.
    """
    if solution.case == CASE_RECOVERY:
        return -solution.nu * hinv_b
    if solution.lam <= 0.0:
        return torch.zeros_like(hinv_g)
    return (hinv_g - solution.nu * hinv_b) / solution.lam


@dataclass(frozen=True)
class _Trial:
    kl: float
    reward_change: float
    cost_change: float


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
        cfg, actor = self.cfg, self.model.actor
        delta = cfg.trust_region_kl
        params = list(actor.parameters())
        theta_old = flat_params(actor)
        c = self.constraint_value(batch)
        with torch.no_grad():
            old_mean, old_log_std = actor.mean(batch.obs), actor.log_std.detach().clone()
            # pi_{theta_k} at the current parameters, so that rho = 1 exactly at theta_k.
            logp_old = actor.log_prob(batch.obs, batch.act)

        # Gradients of both surrogates at theta_k.
        l_r, l_c, _, _ = self.surrogates(batch, logp_old)
        g = flat_grad(l_r, params, retain_graph=True)
        b = flat_grad(l_c, params)
        l_r_old, l_c_old = l_r.item(), l_c.item()
        if not (math.isfinite(l_r_old) and math.isfinite(l_c_old)):
            raise FloatingPointError(f"non-finite surrogates at epoch {progress.epoch}: {l_r_old}, {l_c_old}")

        # Natural gradient directions and the dual.
        fvp = self.fisher_product(batch, old_mean, old_log_std)
        hinv_g = conjugate_gradient(fvp, g, cfg.cg_iters)
        q = (g @ hinv_g).item()
        if c is None:
            hinv_b = torch.zeros_like(g)
            solution = natural_step_dual(q, delta)
        else:
            hinv_b = conjugate_gradient(fvp, b, cfg.cg_iters)
            solution = solve_cpo_dual(
                q, (g @ hinv_b).item(), (b @ hinv_b).item(), c, delta, (b @ b).item()
            )
        step = cpo_step(solution, hinv_g, hinv_b)
        if not torch.isfinite(step).all():
            raise FloatingPointError(f"non-finite CPO step at epoch {progress.epoch} ({solution})")
        xhx = (step @ fvp(step)).item()
        del fvp

        # Backtracking line search.
        cost_allowance = None if c is None else max(0.0, -c)
        check_reward = solution.case >= CASE_FEASIBLE_DUAL

        def evaluate(alpha: float) -> _Trial:
            set_flat_params(actor, theta_old + alpha * step)
            with torch.no_grad():
                new_r, new_c, _, _ = self.surrogates(batch, logp_old)
                kl = self.mean_kl(batch.obs, old_mean, old_log_std)
            return _Trial(kl.item(), new_r.item() - l_r_old, new_c.item() - l_c_old)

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
            set_flat_params(actor, theta_old)
        trial = result.stats if result.stats is not None else _Trial(0.0, 0.0, 0.0)

        with torch.no_grad():
            _, _, reward_surrogate, penalty = self.surrogates(batch, logp_old)
        loss_actor, loss_ewc = -reward_surrogate.item(), penalty.item()

        # Critics: Adam, minibatch 128, 10 passes (spec §3).
        sums, steps = self.update_critics(batch)
        logs = {
            C.LOSS_ACTOR: loss_actor,
            C.LOSS_EWC: loss_ewc,
            C.LOSS_REWARD_CRITIC: sums[0] / steps,
            C.LOSS_COST_CRITIC: sums[1] / steps,
            C.KL: trial.kl,
            C.STOP_ITER: 1.0,
            C.LR: 0.0,
            C.POLICY_STD: actor.log_std.exp().mean().item(),
            C.CPO_CASE: float(solution.case),
            C.CPO_ACCEPTANCE_STEP: result.step_fraction,
            C.CPO_LAMBDA: solution.lam,
            C.CPO_NU: solution.nu,
            C.CPO_REWARD_SURROGATE_CHANGE: trial.reward_change,
            C.CPO_COST_SURROGATE_CHANGE: trial.cost_change,
            C.CPO_XHX: xhx,
            C.CPO_FINAL_STEP_NORM: (result.step_fraction * step).norm().item(),
        }
        bad = {k: v for k, v in logs.items() if not math.isfinite(v)}
        if bad:
            raise FloatingPointError(f"non-finite values at epoch {progress.epoch}: {bad}")
        return logs


class TRPO(CPO):
    """TRPO (Schulman et al. 2015): CPO without the constraint; every step is the natural step."""

    def constraint_value(self, batch: RolloutBatch) -> float | None:
        return None
