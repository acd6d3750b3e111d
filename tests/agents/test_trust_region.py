"""Trust-region pieces: flat views, CG against a direct solve, the Fisher-vector product against an
explicitly built Hessian of the mean KL, and the backtracking line search."""

import pytest
import torch
from torch.func import functional_call

from safecl.agents.base import gaussian_kl
from safecl.agents.networks import GaussianActor
from safecl.agents.trust_region import (
    backtracking_line_search,
    conjugate_gradient,
    fisher_vector_product,
    flat_grad,
    flat_params,
    set_flat_params,
)
from safecl.fast.cpo import gaussian_fisher_vector_product


def _tiny_actor():
    torch.manual_seed(3)
    actor = GaussianActor(obs_dim=3, act_dim=2, hidden_sizes=(4,)).double()
    with torch.no_grad():
        actor.log_std.copy_(torch.tensor([-0.4, 0.2], dtype=torch.float64))
        for p in actor.mean.parameters():  # make the mean depend visibly on the weights
            p.add_(0.3 * torch.randn_like(p))
    return actor, torch.randn(11, 3, dtype=torch.float64)


def test_flat_params_round_trip_and_flat_grad_layout():
    actor, _ = _tiny_actor()
    flat = flat_params(actor)
    assert flat.numel() == sum(p.numel() for p in actor.parameters())
    set_flat_params(actor, flat + 1.0)
    torch.testing.assert_close(flat_params(actor), flat + 1.0)
    flat[0] = 123.0  # a copy: changing it does not touch the module
    assert flat_params(actor)[0] != 123.0
    with pytest.raises(ValueError):
        set_flat_params(actor, flat[:-1])
    # Only log_std (the module's own parameter, so first in the layout) gets a gradient from this
    # scalar: every other entry is an explicit zero.
    params = list(actor.parameters())
    assert params[0] is actor.log_std
    grad = flat_grad((actor.log_std**2).sum(), params)
    k = actor.log_std.numel()
    assert torch.all(grad[k:] == 0)
    torch.testing.assert_close(grad[:k], 2 * actor.log_std.detach())


def test_conjugate_gradient_solves_a_random_spd_system():
    gen = torch.Generator().manual_seed(0)
    m = torch.randn(10, 10, generator=gen, dtype=torch.float64)
    a = m @ m.T + 0.5 * torch.eye(10, dtype=torch.float64)
    b = torch.randn(10, generator=gen, dtype=torch.float64)
    x = conjugate_gradient(lambda v: a @ v, b, iters=15, residual_tol=1e-20)
    torch.testing.assert_close(x, torch.linalg.solve(a, b), rtol=1e-6, atol=1e-8)
    # A zero right-hand side stops at once with x = 0, without a single product.
    calls = []
    zero = conjugate_gradient(lambda v: calls.append(1) or a @ v, torch.zeros(10, dtype=torch.float64))
    assert torch.all(zero == 0) and not calls


def test_conjugate_gradient_stops_after_iters_products():
    a = torch.diag(torch.arange(1.0, 21.0, dtype=torch.float64))
    calls = []
    conjugate_gradient(lambda v: calls.append(1) or a @ v, torch.ones(20, dtype=torch.float64), iters=7)
    assert len(calls) == 7


def test_fisher_vector_product_equals_hessian_of_mean_kl_plus_damping():
    actor, obs = _tiny_actor()
    names = [name for name, _ in actor.named_parameters()]
    shapes = [p.shape for p in actor.parameters()]
    theta = flat_params(actor)
    with torch.no_grad():
        old_mean, old_log_std = actor.mean(obs), actor.log_std.clone()

    def mean_kl_of(flat):
        params, offset = {}, 0
        for name, shape in zip(names, shapes):
            n = shape.numel()
            params[name] = flat[offset : offset + n].view(shape)
            offset += n
        mean_params = {k[5:]: v for k, v in params.items() if k.startswith("mean.")}
        mean = functional_call(actor.mean, mean_params, (obs,))
        return gaussian_kl(old_mean, old_log_std, mean, params["log_std"]).mean()

    hessian = torch.autograd.functional.hessian(mean_kl_of, theta)
    kl = gaussian_kl(old_mean, old_log_std, actor.mean(obs), actor.log_std).mean()
    fvp = fisher_vector_product(kl, actor.parameters(), damping=0.1)
    gen = torch.Generator().manual_seed(1)
    for _ in range(3):  # the closure is reusable
        v = torch.randn(theta.numel(), generator=gen, dtype=torch.float64)
        torch.testing.assert_close(fvp(v), hessian @ v + 0.1 * v, rtol=1e-8, atol=1e-10)
    # Independent check of one block: d^2 KL / d log_std^2 = 2 I at theta_old.
    k = actor.log_std.numel()
    assert names[0] == "log_std"
    torch.testing.assert_close(hessian[:k, :k], 2 * torch.eye(k, dtype=torch.float64))
    # The Fisher is positive semi-definite, so the damped one is positive definite.
    assert torch.linalg.eigvalsh(hessian).min() > -1e-10


@pytest.mark.parametrize("kl_scale", [1.0, 0.5])
def test_closed_form_gaussian_product_equals_the_autograd_product(kl_scale):
    """The fast path's Fisher-vector product is the plain one's, also for the authors' per-dimension
    mean KL (the summed KL times 1/A = 0.5 here), where only H and not the damping scales."""
    actor, obs = _tiny_actor()
    actor, obs = actor.float(), obs.float()  # the closed form works in float32, as the fast path
    with torch.no_grad():
        old_mean, old_log_std = actor.mean(obs), actor.log_std.clone()
    kl = kl_scale * gaussian_kl(old_mean, old_log_std, actor.mean(obs), actor.log_std).mean()
    autograd = fisher_vector_product(kl, actor.parameters(), damping=0.1)
    closed = gaussian_fisher_vector_product(actor, obs, damping=0.1, kl_scale=kl_scale)
    gen = torch.Generator().manual_seed(4)
    for _ in range(3):
        v = torch.randn(flat_params(actor).numel(), generator=gen)
        torch.testing.assert_close(closed(v), autograd(v), rtol=1e-5, atol=1e-6)
    # The log-std block is 2 * kl_scale I: the damped product of a pure log-std direction.
    e = torch.zeros(flat_params(actor).numel())
    e[0] = 1.0
    assert closed(e)[0].item() == pytest.approx(2 * kl_scale + 0.1)


def test_fisher_vector_product_does_not_build_the_matrix():
    """CG on the damped Fisher reproduces a direct solve with the explicit matrix."""
    actor, obs = _tiny_actor()
    with torch.no_grad():
        old_mean, old_log_std = actor.mean(obs), actor.log_std.clone()
    kl = gaussian_kl(old_mean, old_log_std, actor.mean(obs), actor.log_std).mean()
    fvp = fisher_vector_product(kl, actor.parameters(), damping=0.1)
    n = flat_params(actor).numel()
    matrix = torch.stack([fvp(e) for e in torch.eye(n, dtype=torch.float64)], dim=1)
    torch.testing.assert_close(matrix, matrix.T, rtol=1e-8, atol=1e-10)
    g = torch.randn(n, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    x = conjugate_gradient(fvp, g, iters=200, residual_tol=1e-24)
    torch.testing.assert_close(x, torch.linalg.solve(matrix, g), rtol=1e-5, atol=1e-7)


def test_line_search_keeps_the_first_accepted_fraction():
    tried = []

    def evaluate(alpha):
        tried.append(alpha)
        return alpha

    result = backtracking_line_search(evaluate, lambda a: a < 0.7, max_steps=15, fraction=0.8)
    assert result.accepted and result.trials == 3
    assert result.step_fraction == pytest.approx(0.64) and result.stats == pytest.approx(0.64)
    assert tried == pytest.approx([1.0, 0.8, 0.64])


def test_line_search_rejects_after_max_steps():
    tried = []
    result = backtracking_line_search(lambda a: tried.append(a) or a, lambda a: False, 15, 0.8)
    assert not result.accepted and result.step_fraction == 0.0 and result.stats is None
    assert len(tried) == 15 and tried[-1] == pytest.approx(0.8**14)


@pytest.mark.parametrize("reduction", ["mean", "sum"])
def test_the_two_products_agree_as_the_cpo_update_builds_them(reduction):
    """The plain path's product of ``CPO.mean_kl`` and the fast path's closed form with
    ``CPO.kl_scale``, on the study's network (64, 64) and HalfCheetah's sizes: the same damped
    Fisher for either KL reduction, so the two paths solve the same trust-region problem."""
    from safecl.agents import make_agent
    from safecl.config import profile_config

    cfg = profile_config("smoke", algo="cpo", trust_region_kl_reduction=reduction)
    torch.manual_seed(5)
    agent = make_agent(cfg, 17, 6)
    actor = agent.model.actor
    with torch.no_grad():
        actor.log_std.copy_(torch.linspace(-0.8, 0.3, 6))
    obs = 2 * torch.randn(300, 17)
    with torch.no_grad():
        old_mean, old_log_std = actor.mean(obs), actor.log_std.clone()
    plain = fisher_vector_product(agent.mean_kl(obs, old_mean, old_log_std), list(actor.parameters()),
                                  cfg.cg_damping)
    fast = gaussian_fisher_vector_product(actor, obs, cfg.cg_damping, agent.kl_scale)
    assert agent.kl_scale == (1 / 6 if reduction == "mean" else 1.0)
    gen = torch.Generator().manual_seed(6)
    for _ in range(3):
        v = torch.randn(flat_params(actor).numel(), generator=gen)
        torch.testing.assert_close(fast(v), plain(v), rtol=1e-4, atol=1e-5)  # entries up to ~8
