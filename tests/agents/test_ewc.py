"""The EWC Fisher against a slow per-sample loop, and the penalty and its gradient by hand."""

import pytest
import torch

from safecl.agents.ewc import EWC, diagonal_fisher
from safecl.agents.networks import GaussianActor


def _actor_and_data(n=37):
    torch.manual_seed(0)
    actor = GaussianActor(obs_dim=5, act_dim=2, hidden_sizes=(8, 8))
    with torch.no_grad():
        actor.log_std.fill_(-0.3)
    return actor, torch.randn(n, 5), torch.randn(n, 2)


def test_fisher_equals_mean_of_squared_per_sample_gradients():
    actor, obs, act = _actor_and_data()
    reference = {name: torch.zeros_like(p) for name, p in actor.named_parameters()}
    for o, a in zip(obs, act):
        actor.zero_grad()
        actor.log_prob(o[None], a[None]).sum().backward()
        for name, p in actor.named_parameters():
            reference[name] += p.grad**2 / obs.shape[0]
    fast = diagonal_fisher(actor, obs, act, chunk_size=10)  # several chunks, one ragged
    assert set(fast) == set(reference)
    for name in reference:
        torch.testing.assert_close(fast[name], reference[name], rtol=1e-5, atol=1e-7)


def test_penalty_is_lambda_times_fisher_weighted_squared_distance_and_its_gradient():
    actor, obs, act = _actor_and_data()
    ewc = EWC(strength=10.0)
    assert ewc.penalty(actor).item() == 0.0
    ewc.consolidate("nominal", actor, obs, act)
    assert ewc.penalty(actor).item() == 0.0  # at the anchor
    fisher = ewc.memory["nominal"]["fisher"]["log_std"]
    with torch.no_grad():
        actor.log_std.add_(torch.tensor([0.5, -1.0]))
    expected = 10.0 * (fisher[0] * 0.25 + fisher[1] * 1.0)
    actor.zero_grad()
    penalty = ewc.penalty(actor)
    penalty.backward()
    assert penalty.item() == pytest.approx(expected.item(), rel=1e-6)
    # d/dtheta lambda F (theta - theta*)^2 = 2 lambda F (theta - theta*)
    torch.testing.assert_close(actor.log_std.grad, 2 * 10.0 * fisher * torch.tensor([0.5, -1.0]))


def test_revisit_overwrites_and_tasks_sum():
    actor, obs, act = _actor_and_data()
    ewc = EWC(strength=1.0)
    ewc.consolidate("nominal", actor, obs, act)
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(0.1)
    ewc.consolidate("back", actor, obs, act)
    p_back_only = EWC(1.0)
    p_back_only.memory = {"nominal": ewc.memory["nominal"]}
    single = p_back_only.penalty(actor).item()
    assert single > 0
    assert ewc.penalty(actor).item() == pytest.approx(single)  # 'back' anchor is at theta: adds 0
    ewc.consolidate("nominal", actor, obs, act)  # revisit: overwritten at the current theta
    assert sorted(ewc.memory) == ["back", "nominal"]
    assert ewc.penalty(actor).item() == 0.0
