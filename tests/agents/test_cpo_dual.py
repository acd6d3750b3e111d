"""CPO's dual: the closed-form step against hand-solved and brute-checked QCQPs, every case."""

import math

import pytest
import torch

from safecl.agents.cpo_dual import (
    CASE_FEASIBLE_DUAL,
    CASE_FEASIBLE_INACTIVE,
    CASE_INFEASIBLE_DUAL,
    CASE_NO_COST_GRADIENT,
    CASE_RECOVERY,
    cpo_step,
    solve_cpo_dual,
)

F64 = torch.float64


# --- the dual on hand-made problems ---------------------------------------------------------------
def solve(g, b, c, delta, h=None):
    """CPO's step for max g.x s.t. b.x + c <= 0, x.Hx/2 <= delta, via solve_cpo_dual + cpo_step."""
    g, b = torch.tensor(g, dtype=F64), torch.tensor(b, dtype=F64)
    h = torch.eye(len(g), dtype=F64) if h is None else h
    xg, xb = torch.linalg.solve(h, g), torch.linalg.solve(h, b)
    sol = solve_cpo_dual((g @ xg).item(), (g @ xb).item(), (b @ xb).item(), c, delta, (b @ b).item())
    return sol, cpo_step(sol, xg, xb)


def reference_2d(g, b, c, delta, h):
    """Exact optimum of the 2-D QCQP by geometry in whitened coordinates y = H^1/2 x.

    There the trust region is the disk |y| <= R = sqrt(2 delta) and the objective/constraint
    vectors are H^-1/2 g, H^-1/2 b. Returns None when the feasible set is empty.
    """
    evals, evecs = torch.linalg.eigh(h)
    h_inv_half = evecs @ torch.diag(evals**-0.5) @ evecs.T
    gt, bt = h_inv_half @ g, h_inv_half @ b
    radius = math.sqrt(2 * delta)
    best = radius * gt / gt.norm()
    if bt @ best + c <= 1e-12:
        return h_inv_half @ best
    dist = -c / bt.norm()  # the line bt.y = -c, at signed distance dist along bt
    if abs(dist) > radius:
        return None
    unit = bt / bt.norm()
    perp = torch.stack([-unit[1], unit[0]])
    half = math.sqrt(radius**2 - dist**2)
    ends = [dist * unit + half * perp, dist * unit - half * perp]
    return h_inv_half @ max(ends, key=lambda y: (gt @ y).item())


def test_feasible_and_inactive_is_the_trpo_step():
    delta = 0.5  # trust region radius 1 for H = I
    # Whole trust region feasible (c^2/s = 4 > 2 delta): case 3.
    sol, step = solve([3.0, 0.0], [0.0, 1.0], c=-2.0, delta=delta)
    assert sol.case == CASE_FEASIBLE_INACTIVE and sol.nu == 0.0
    torch.testing.assert_close(step, torch.tensor([1.0, 0.0], dtype=F64))
    # Boundary crosses the trust region but the TRPO step stays feasible: case 2 with nu* = 0.
    sol, step = solve([3.0, 0.0], [0.0, 1.0], c=-0.05, delta=delta)
    assert sol.case == CASE_FEASIBLE_DUAL and sol.nu == 0.0
    q = 9.0
    assert sol.lam == pytest.approx(math.sqrt(q / (2 * delta)))
    torch.testing.assert_close(step, math.sqrt(2 * delta / q) * torch.tensor([3.0, 0.0], dtype=F64))
    # A step that lowers the cost (g and b opposed) is never held back.
    sol, step = solve([1.0, -1.0], [0.0, 1.0], c=-0.1, delta=delta)
    assert sol.nu == 0.0
    torch.testing.assert_close(step, torch.tensor([1.0, -1.0], dtype=F64) / math.sqrt(2))


def test_feasible_and_active_lands_on_the_constraint_boundary():
    # max x + y s.t. y <= 0.2, x^2 + y^2 <= 1: optimum (sqrt(1 - 0.04), 0.2).
    sol, step = solve([1.0, 1.0], [0.0, 1.0], c=-0.2, delta=0.5)
    assert sol.case == CASE_FEASIBLE_DUAL and sol.nu > 0 and sol.lam > 0
    torch.testing.assert_close(step, torch.tensor([math.sqrt(0.96), 0.2], dtype=F64))


def test_infeasible_but_reachable_steps_to_the_best_feasible_point():
    # max x + y s.t. y + 0.5 <= 0, x^2 + y^2 <= 1: optimum (sqrt(0.75), -0.5).
    sol, step = solve([1.0, 1.0], [0.0, 1.0], c=0.5, delta=0.5)
    assert sol.case == CASE_INFEASIBLE_DUAL
    torch.testing.assert_close(step, torch.tensor([math.sqrt(0.75), -0.5], dtype=F64))
    # c = 0 exactly (on the limit) with the reward pulling into the cost: still case 1.
    sol, step = solve([1.0, 1.0], [0.0, 1.0], c=0.0, delta=0.5)
    assert sol.case == CASE_INFEASIBLE_DUAL
    torch.testing.assert_close(step, torch.tensor([1.0, 0.0], dtype=F64))


def test_infeasible_recovery_steps_down_the_cost_gradient():
    # y + 2 <= 0 is out of reach of the unit disk: x = -sqrt(2 delta / s) H^-1 b.
    h = torch.tensor([[2.0, 0.3], [0.3, 0.5]], dtype=F64)
    b = torch.tensor([0.4, 1.0], dtype=F64)
    s = (b @ torch.linalg.solve(h, b)).item()
    c = 2.0 * math.sqrt(2 * 0.5 * s)  # c^2 / s = 4 > 2 delta = 1
    sol, step = solve([1.0, 1.0], b.tolist(), c=c, delta=0.5, h=h)
    assert sol.case == CASE_RECOVERY and sol.lam == 0.0
    torch.testing.assert_close(step, -math.sqrt(2 * 0.5 / s) * torch.linalg.solve(h, b))
    assert 0.5 * step @ h @ step == pytest.approx(0.5)  # on the trust-region boundary


def test_no_cost_gradient_is_the_unconstrained_case():
    for c in (-3.0, 0.0, 4.0):
        sol, step = solve([3.0, 4.0], [0.0, 0.0], c=c, delta=0.5)
        assert sol.case == CASE_NO_COST_GRADIENT and sol.nu == 0.0
        torch.testing.assert_close(step, torch.tensor([0.6, 0.8], dtype=F64))


def test_parallel_reward_and_cost_gradients_stop_exactly_at_the_limit():
    # g = 2 b: the best feasible point is the smallest step onto b.x = -c, x = -(c/s) b.
    sol, step = solve([2.0, 2.0], [1.0, 1.0], c=-0.3, delta=0.5)
    assert sol.case == CASE_FEASIBLE_DUAL
    torch.testing.assert_close(step, torch.tensor([0.15, 0.15], dtype=F64))
    sol, step = solve([2.0, 2.0], [1.0, 1.0], c=0.3, delta=0.5)
    assert sol.case == CASE_INFEASIBLE_DUAL
    torch.testing.assert_close(step, torch.tensor([-0.15, -0.15], dtype=F64))


def test_random_problems_match_the_geometric_optimum():
    gen = torch.Generator().manual_seed(0)
    seen = set()
    for _ in range(300):
        m = torch.randn(2, 2, generator=gen, dtype=F64)
        h = m @ m.T + 0.2 * torch.eye(2, dtype=F64)
        g, b = torch.randn(2, generator=gen, dtype=F64), torch.randn(2, generator=gen, dtype=F64)
        c = 2 * torch.randn((), generator=gen, dtype=F64).item()
        delta = 0.5 * torch.rand((), generator=gen, dtype=F64).item() + 0.01
        xg, xb = torch.linalg.solve(h, g), torch.linalg.solve(h, b)
        q, r, s = (g @ xg).item(), (g @ xb).item(), (b @ xb).item()
        if q - r * r / s < 1e-3 * q:  # near-parallel: the floor on A applies (tested above)
            continue
        sol = solve_cpo_dual(q, r, s, c, delta, (b @ b).item())
        step = cpo_step(sol, xg, xb)
        seen.add(sol.case)
        ref = reference_2d(g, b, c, delta, h)
        if ref is None:
            assert sol.case == CASE_RECOVERY
            continue
        assert sol.case != CASE_RECOVERY
        torch.testing.assert_close(step, ref, rtol=1e-6, atol=1e-8)
        assert (b @ step + c).item() <= 1e-8, (b @ step + c).item()
        assert (0.5 * step @ h @ step).item() <= delta * (1 + 1e-8), ((0.5 * step @ h @ step).item(), delta)
    assert seen == {CASE_RECOVERY, CASE_INFEASIBLE_DUAL, CASE_FEASIBLE_DUAL, CASE_FEASIBLE_INACTIVE}


def test_non_finite_dual_inputs_raise():
    with pytest.raises(FloatingPointError):
        solve_cpo_dual(1.0, float("nan"), 1.0, -1.0, 0.01)
