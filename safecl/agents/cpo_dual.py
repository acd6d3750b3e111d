"""CPO's step (Achiam et al. 2017), solved through its dual: pure functions of a few scalars.

:class:`safecl.agents.cpo.CPO` computes, at theta_k, the gradients g = grad L_r and b = grad L_c
of its reward and cost surrogates (the reward surrogate carries the EWC penalty for cpo-ewc).
With H the (damped) Fisher of the mean KL (the per-sample KL summed over action dimensions,
divided by A under the authors' ``"mean"`` reduction, see
:attr:`safecl.agents.cpo.CPO.kl_scale`), c = J_c - d (the recent mean episode cost minus the cost
limit d) and x = theta - theta_k, CPO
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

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
