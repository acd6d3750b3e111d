"""Trust-region machinery shared by TRPO and CPO (Schulman et al. 2015; Achiam et al. 2017).

Both algorithms take one step per epoch in the flat parameter vector theta of the actor,

    theta_{k+1} = theta_k + alpha * Delta,    Delta ~ argmax_x g^T x  s.t.  (1/2) x^T H x <= delta,

where g is the gradient of a surrogate objective and H is the Fisher information of the policy at
theta_k, i.e. the Hessian of the mean KL divergence

    KLbar(theta) = E_s[ KL( pi_{theta_k}(.|s) || pi_theta(.|s) ) ]

at theta = theta_k (Achiam et al. 2017, sec. 6; Schulman et al. 2015, appendix C). Three pieces are
needed and kept here, free of any algorithm:

- flat views of a module's parameters and gradients (:func:`flat_params`, :func:`set_flat_params`,
  :func:`flat_grad`), so that the step is ordinary vector algebra;
- the damped Fisher-vector product ``v -> (H + damping I) v`` by double back-propagation,
  ``H v = d/dtheta [ (d KLbar / d theta) . v ]``, which never builds the n x n matrix H
  (:func:`fisher_vector_product`; the fast backend has the same product in closed form,
  :func:`safecl.fast.cpo.gaussian_fisher_vector_product`);
- conjugate gradient for ``H x = g`` from such products (:func:`conjugate_gradient`), and the
  backtracking line search ``alpha = fraction^j, j = 0, 1, ...`` that keeps the first step an
  acceptance predicate allows (:func:`backtracking_line_search`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Generic, Iterable, Sequence, TypeVar

import torch
from torch import nn

Stats = TypeVar("Stats")


# --- flat views ---------------------------------------------------------------------------------
def flat_params(module: nn.Module) -> torch.Tensor:
    """All of ``module``'s parameters, detached and concatenated into one vector (a copy)."""
    return torch.cat([p.detach().reshape(-1) for p in module.parameters()]).clone()


def set_flat_params(module: nn.Module, flat: torch.Tensor) -> None:
    """Write the vector ``flat`` (as laid out by :func:`flat_params`) into ``module`` in place."""
    params = list(module.parameters())
    total = sum(p.numel() for p in params)
    if flat.numel() != total:
        raise ValueError(f"flat vector has {flat.numel()} entries, the module {total} parameters")
    offset = 0
    with torch.no_grad():
        for p in params:
            n = p.numel()
            p.copy_(flat[offset : offset + n].view_as(p))
            offset += n


def flat_grad(
    scalar: torch.Tensor,
    params: Sequence[torch.Tensor],
    retain_graph: bool = False,
    create_graph: bool = False,
) -> torch.Tensor:
    """d scalar / d params as one vector; parameters the scalar does not depend on get zeros.

    ``create_graph=True`` (for a second derivative) also keeps the graph.
    """
    grads = torch.autograd.grad(
        scalar, list(params), retain_graph=retain_graph or create_graph, create_graph=create_graph,
        allow_unused=True,
    )
    return torch.cat(
        [(torch.zeros_like(p) if g is None else g).reshape(-1) for p, g in zip(params, grads)]
    )


# --- Fisher-vector product ----------------------------------------------------------------------
def fisher_vector_product(
    mean_kl: torch.Tensor, params: Iterable[torch.Tensor], damping: float = 0.1
) -> Callable[[torch.Tensor], torch.Tensor]:
    """The damped Fisher-vector product ``v -> H v + damping * v`` at the current parameters.

    ``mean_kl`` is KLbar(theta) = mean_s KL(pi_old || pi_theta) built with the old policy's
    statistics *detached*, evaluated at theta = theta_old. There its value and gradient are zero
    but its Hessian is the Fisher information H (Schulman et al. 2015, appendix C.1). With
    ``k(theta) = grad KLbar(theta)`` built once with ``create_graph=True``,

        H v = grad_theta ( k(theta) . v ),

    one extra backward pass per product, never materialising the n x n matrix. ``damping`` (0.1,
    spec §3) adds ``damping * v``: it keeps conjugate gradient well conditioned where the sampled
    Fisher is nearly singular. The returned closure must be used before the parameters change.
    """
    params = list(params)
    kl_grad = flat_grad(mean_kl, params, create_graph=True)

    def product(v: torch.Tensor) -> torch.Tensor:
        hv = flat_grad(kl_grad @ v.detach(), params, retain_graph=True)
        return hv + damping * v

    return product


# --- conjugate gradient -------------------------------------------------------------------------
def conjugate_gradient(
    Avp: Callable[[torch.Tensor], torch.Tensor],
    b: torch.Tensor,
    iters: int = 15,
    residual_tol: float = 1e-10,
) -> torch.Tensor:
    """Approximately solve ``A x = b`` for symmetric positive-definite ``A`` given only ``Avp(v) = A v``.

    Hestenes-Stiefel conjugate gradient from x_0 = 0, r_0 = p_0 = b:

        alpha_i = r_i^T r_i / p_i^T A p_i
        x_{i+1} = x_i + alpha_i p_i,        r_{i+1} = r_i - alpha_i A p_i
        beta_i  = r_{i+1}^T r_{i+1} / r_i^T r_i,   p_{i+1} = r_{i+1} + beta_i p_i

    stopping after ``iters`` products (15, spec §3) or once r^T r < ``residual_tol``. In exact
    arithmetic it is exact after n iterations for an n x n system; TRPO and CPO use the truncated
    solve x ~ H^-1 g.
    """
    x = torch.zeros_like(b)
    r = b.clone()
    p = b.clone()
    rr = r @ r
    for _ in range(iters):
        if rr < residual_tol:
            break
        Ap = Avp(p)
        alpha = rr / (p @ Ap)
        x = x + alpha * p
        r = r - alpha * Ap
        rr_next = r @ r
        p = r + (rr_next / rr) * p
        rr = rr_next
    return x


# --- backtracking line search -------------------------------------------------------------------
@dataclass(frozen=True)
class LineSearchResult(Generic[Stats]):
    """Outcome of :func:`backtracking_line_search`.

    ``step_fraction`` is the accepted alpha (0.0 when every trial was rejected), ``stats`` what
    ``evaluate`` returned for it (``None`` when rejected) and ``trials`` how many were evaluated.
    """

    accepted: bool
    step_fraction: float
    stats: Stats | None
    trials: int


def backtracking_line_search(
    evaluate: Callable[[float], Stats],
    accept: Callable[[Stats], bool],
    max_steps: int = 15,
    fraction: float = 0.8,
) -> LineSearchResult[Stats]:
    """Try alpha = fraction^j for j = 0 .. max_steps - 1 and keep the first accepted one.

    ``evaluate(alpha)`` puts the candidate theta_k + alpha * Delta in place and measures it (KL,
    surrogate changes, ...); ``accept(stats)`` says whether that candidate is good enough. When no
    trial is accepted the caller must restore theta_k: this helper does not know the parameters.
    spec §3 / SafePO: at most 15 trials, fraction 0.8, so the smallest trial is 0.8^14 ~ 0.044.
    """
    alpha = 1.0
    for trial in range(1, max_steps + 1):
        stats = evaluate(alpha)
        if accept(stats):
            return LineSearchResult(True, alpha, stats, trial)
        alpha *= fraction
    return LineSearchResult(False, 0.0, None, max_steps)
