"""GAE, bootstrapping and advantage normalisation against hand-computed values."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from safecl.agents.buffer import RolloutBuffer, compute_gae, standardize


def _gae(next_values, episode_end, gamma=0.5, lam=0.5):
    rewards = torch.tensor([1.0, 1.0, 1.0])
    values = torch.tensor([0.5, 0.5, 0.5])
    return compute_gae(rewards, values, torch.tensor(next_values), torch.tensor(episode_end), gamma, lam)


def test_gae_bootstraps_truncation_with_the_final_state_value():
    # deltas = r + g * V(s') - V(s) = [0.75, 0.75, 1 + 0.5 * 2 - 0.5 = 1.5]
    adv, ret = _gae([0.5, 0.5, 2.0], [False, False, True])
    assert adv.tolist() == pytest.approx([1.03125, 1.125, 1.5])
    assert ret.tolist() == pytest.approx([1.53125, 1.625, 2.0])


def test_gae_does_not_bootstrap_termination():
    # the last delta is r - V(s) = 0.5: nothing follows a terminal state
    adv, _ = _gae([0.5, 0.5, 0.0], [False, False, True])
    assert adv.tolist() == pytest.approx([0.96875, 0.875, 0.5])


def test_gae_recursion_stops_at_an_episode_end():
    # episode ends at t=1 (terminated), a new one starts at t=2 and is cut by the epoch
    adv, _ = _gae([0.5, 0.0, 0.5], [False, True, True])
    # deltas [0.75, 0.5, 0.75]; A2 = 0.75; A1 = 0.5 (no carry across the end); A0 = 0.75 + 0.25*0.5
    assert adv.tolist() == pytest.approx([0.875, 0.5, 0.75])


def test_gae_with_lambda_one_is_the_discounted_return_minus_value():
    rewards = torch.tensor([1.0, 2.0, 3.0])
    values = torch.zeros(3)
    adv, _ = compute_gae(rewards, values, torch.tensor([0.0, 0.0, 10.0]),
                         torch.tensor([False, False, True]), 0.9, 1.0)
    assert adv[0].item() == pytest.approx(1 + 0.9 * 2 + 0.81 * 3 + 0.729 * 10)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-100, 100), min_size=2, max_size=50))
def test_standardize_gives_zero_mean_unit_std(values):
    x = torch.tensor(values, dtype=torch.float64)
    if x.std(unbiased=False) < 1e-3:
        return
    z = standardize(x)
    s = x.std(unbiased=False).item()
    assert z.mean().item() == pytest.approx(0.0, abs=1e-9)
    # The 1e-8 in the denominator makes the std s / (s + 1e-8), not exactly 1.
    assert z.std(unbiased=False).item() == pytest.approx(s / (s + 1e-8), rel=1e-12)


def test_buffer_finish_standardizes_reward_and_centres_cost_advantages():
    buf = RolloutBuffer(steps=4, num_envs=2, obs_dim=3, act_dim=1)
    buf.rewards = torch.arange(8.0).reshape(4, 2)
    buf.costs = torch.tensor([[1.0, 0.0], [0.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    buf.episode_end[-1] = True
    batch = buf.finish(gamma=0.99, lam_r=0.95, lam_c=0.95, mean_episode_cost=3.0)
    assert len(batch) == 8
    assert batch.adv_r.mean().item() == pytest.approx(0.0, abs=1e-6)
    assert batch.adv_r.std(unbiased=False).item() == pytest.approx(1.0, abs=1e-5)
    assert batch.adv_c.mean().item() == pytest.approx(0.0, abs=1e-6)
    assert batch.adv_c.std().item() > 0.1  # centred, not scaled away
    assert batch.mean_episode_cost == 3.0
