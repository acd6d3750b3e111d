"""The Lagrange multiplier moves in the right direction and stays non-negative; reward shaping."""

import pytest
import torch

from safecl import columns as C
from safecl.agents import make_agent
from safecl.agents.ppo_lag import LagrangeMultiplier
from safecl.config import profile_config


def test_multiplier_rises_when_cost_exceeds_the_limit_and_falls_when_below():
    lag = LagrangeMultiplier(init=1.0, lr=0.035, cost_limit=25.0)
    up = lag.update(mean_episode_cost=40.0)
    assert up > 1.0
    lag2 = LagrangeMultiplier(init=1.0, lr=0.035, cost_limit=25.0)
    assert lag2.update(mean_episode_cost=10.0) < 1.0


def test_multiplier_is_projected_to_non_negative():
    lag = LagrangeMultiplier(init=0.001, lr=0.035, cost_limit=25.0)
    for _ in range(5):
        value = lag.update(mean_episode_cost=0.0)
    assert value == 0.0


def test_safe_ewc_learns_from_r_minus_beta_c_and_ppo_from_r():
    reward, cost = torch.tensor([1.0, 2.0]), torch.tensor([0.0, 1.0])
    safe = make_agent(profile_config("smoke", algo="safe-ewc", cost_beta=5.0), 4, 2)
    assert safe.learning_reward(reward, cost).tolist() == [1.0, -3.0]
    assert safe.ewc is not None and safe.ewc.strength == 10.0
    ppo = make_agent(profile_config("smoke", algo="ppo"), 4, 2)
    assert ppo.learning_reward(reward, cost).tolist() == [1.0, 2.0]
    assert ppo.ewc is None


def test_lagrangian_advantage_mixes_reward_and_cost():
    from safecl.agents.buffer import RolloutBatch

    agent = make_agent(profile_config("smoke", algo="ppo-lag", lagrange_init=1.0, lagrange_lr=1e-9), 4, 2)
    batch = RolloutBatch(obs=torch.zeros(2, 4), act=torch.zeros(2, 2), logp=torch.zeros(2),
                         adv_r=torch.tensor([1.0, -1.0]), adv_c=torch.tensor([1.0, 0.0]),
                         ret_r=torch.zeros(2), ret_c=torch.zeros(2), mean_episode_cost=25.0)
    adv, logs = agent.policy_advantage(batch)
    lam = logs[C.LAGRANGE_MULTIPLIER]
    assert lam == pytest.approx(1.0, abs=1e-6)
    assert adv.tolist() == pytest.approx([(1 - lam) / (1 + lam), -1 / (1 + lam)])
