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
  (:func:`fisher_vector_product`), and the same product in closed form for the Gaussian policy,
  a forward-mode and a backward pass by hand (:func:`gaussian_fisher_vector_product`, the fast
  path's);
- conjugate gradient for ``H x = g`` from such products (:func:`conjugate_gradient`), and the
  backtracking line search ``alpha = fraction^j, j = 0, 1, ...`` that keeps the first step an
  acceptance predicate allows (:func:`backtracking_line_search`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Generic, Iterable, Sequence, TypeVar

import torch
from torch import nn

from safecl.agents.networks import (
    GaussianActor,
    StackedMLP,
    linear_layers,
    stacked_mlp_backward,
    stacked_mlp_forward,
    stacked_mlp_jvp,
    tanh_derivatives,
)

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


def gaussian_fisher_vector_product(
    actor: GaussianActor, obs: torch.Tensor, damping: float = 0.1, kl_scale: float = 1.0
) -> Callable[[torch.Tensor], torch.Tensor]:
    """:func:`fisher_vector_product` of a Gaussian policy with a state-independent log-std, in
    closed form: the same Hessian of the mean KL at the current parameters, without autograd.

    With KL = sum_j [log s_j - log s0_j + (s0_j^2 + (mu0_j - mu_j)^2) / (2 s_j^2) - 1/2], at
    theta = theta_old (mu = mu0, s = s0) every term with a factor mu - mu0 vanishes, and so do the
    second derivatives of mu itself (they multiply d KL / d mu = 0), leaving

        H = [ 2 I                0                          ]   (log-std block)
            [ 0     (1/N) sum_n J_n^T diag(1 / s^2) J_n     ]   (mean network block)

    with J_n the Jacobian of mu(s_n) in the mean network's parameters. A product is one
    forward-mode pass (:func:`stacked_mlp_jvp`) and one hand-written backward
    (:func:`stacked_mlp_backward`) over the batch; the vector is laid out as
    :func:`flat_params` of ``actor`` lays it out. ``kl_scale`` multiplies the KL (and so H, not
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
