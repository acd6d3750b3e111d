"""CPO: the trust region and the line search on real updates, checkpoints, EWC in the surrogate,
and a tiny constrained bandit on which CPO respects the cost limit while PPO does not (the dual
itself: test_cpo_dual.py)."""

import io
import math

import pytest
import torch

from safecl import columns as C
from safecl.agents import UpdateProgress, make_agent
from safecl.agents.base import gaussian_kl
from safecl.agents.buffer import RolloutBatch, standardize
from safecl.agents.cpo import CPO, TRPO
from safecl.agents.cpo_dual import CASE_FEASIBLE_DUAL, CASE_NO_COST_GRADIENT
from safecl.config import profile_config


# --- the agent on random data ---------------------------------------------------------------------
def random_batch(agent, n=256, obs_dim=4, mean_cost=10.0, seed=0):
    gen = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, obs_dim, generator=gen)
    act, logp, _, _ = agent.model.step(obs, gen)
    adv_c = torch.randn(n, generator=gen) + obs[:, 0]
    return RolloutBatch(
        obs=obs, act=act, logp=logp, adv_r=standardize(torch.randn(n, generator=gen) + act.sum(-1)),
        adv_c=adv_c - adv_c.mean(), ret_r=torch.randn(n, generator=gen),
        ret_c=torch.randn(n, generator=gen), mean_episode_cost=mean_cost,
    )


EXPECTED_KEYS = {
    C.KL, C.STOP_ITER, C.LR, C.CPO_CASE, C.CPO_ACCEPTANCE_STEP, C.CPO_LAMBDA,
    C.CPO_NU, C.CPO_REWARD_SURROGATE_CHANGE, C.CPO_COST_SURROGATE_CHANGE, C.CPO_XHX,
    C.CPO_FINAL_STEP_NORM, C.LOSS_ACTOR, C.LOSS_EWC, C.LOSS_REWARD_CRITIC,
    C.LOSS_COST_CRITIC, C.POLICY_STD,
}


@pytest.mark.parametrize("reduction", ["mean", "sum"])
def test_every_accepted_step_stays_in_the_trust_region_and_keys_are_fixed(reduction):
    torch.set_num_threads(1)
    cfg = profile_config("smoke", algo="cpo", cost_limit=25.0, trust_region_kl_reduction=reduction)
    agent = make_agent(cfg, obs_dim=4, act_dim=2)
    per_dim = 0.5 if reduction == "mean" else 1.0  # the mean over A = 2 action dimensions
    assert isinstance(agent, CPO) and agent.reward_critic_opt.param_groups[0]["lr"] == 1e-3
    actor = agent.model.actor
    cases, rejected = set(), 0
    # Far below, just below, just above, far above and exactly at the limit (c = J_c - 25).
    for epoch, mean_cost in enumerate([0.0, 24.99, 25.01, 60.0, 24.999, 25.001, 25.0]):
        batch = random_batch(agent, mean_cost=mean_cost, seed=epoch)
        with torch.no_grad():
            old_mean, old_log_std = actor.mean(batch.obs), actor.log_std.clone()
        before = [p.detach().clone() for p in actor.parameters()]
        logs = agent.update(batch, UpdateProgress(epoch, 7))
        assert set(logs) == EXPECTED_KEYS
        assert all(math.isfinite(v) for v in logs.values())
        cases.add(logs[C.CPO_CASE])
        with torch.no_grad():
            kl = per_dim * gaussian_kl(old_mean, old_log_std, actor.mean(batch.obs),
                                       actor.log_std).mean().item()
        assert kl <= cfg.trust_region_kl + 1e-6
        assert logs[C.KL] == pytest.approx(kl, abs=1e-6)
        if logs[C.CPO_ACCEPTANCE_STEP] == 0.0:  # rejected: the actor is exactly where it was
            rejected += 1
            assert all(torch.equal(a, p) for a, p in zip(before, actor.parameters()))
            assert logs[C.CPO_FINAL_STEP_NORM] == 0.0 and logs[C.KL] == 0.0
        else:
            assert logs[C.CPO_ACCEPTANCE_STEP] in [pytest.approx(0.8**j) for j in range(15)]
            assert logs[C.CPO_COST_SURROGATE_CHANGE] <= max(0.0, cfg.cost_limit - mean_cost) + 1e-7
            if logs[C.CPO_CASE] >= CASE_FEASIBLE_DUAL:
                assert logs[C.CPO_REWARD_SURROGATE_CHANGE] >= 0.0
            assert logs[C.CPO_FINAL_STEP_NORM] > 0
    assert cases == {0.0, 1.0, 2.0, 3.0} and 0 < rejected < 7


def test_trpo_ignores_the_constraint_and_logs_the_same_keys():
    cfg = profile_config("smoke", algo="trpo")
    agent = make_agent(cfg, obs_dim=4, act_dim=2)
    assert isinstance(agent, TRPO) and agent.ewc is None
    for epoch in range(2):
        logs = agent.update(random_batch(agent, mean_cost=1e4, seed=epoch), UpdateProgress(epoch, 2))
        assert set(logs) == EXPECTED_KEYS
        assert logs[C.CPO_CASE] == CASE_NO_COST_GRADIENT and logs[C.CPO_NU] == 0.0
        assert logs[C.KL] <= cfg.trust_region_kl + 1e-6
        assert logs[C.CPO_REWARD_SURROGATE_CHANGE] >= 0.0


def test_non_finite_advantages_raise():
    agent = make_agent(profile_config("smoke", algo="cpo"), obs_dim=4, act_dim=2)
    batch = random_batch(agent)
    batch.adv_r[3] = float("nan")
    with pytest.raises(FloatingPointError):
        agent.update(batch, UpdateProgress(0, 1))


def test_checkpoint_round_trip_reproduces_the_next_update():
    cfg = profile_config("smoke", algo="cpo-ewc")
    agent = make_agent(cfg, obs_dim=4, act_dim=2)
    agent.update(random_batch(agent, seed=1), UpdateProgress(0, 3))
    agent.on_task_end("nominal", random_batch(agent, seed=2))
    buffer = io.BytesIO()
    torch.save(agent.state_dict(), buffer)
    buffer.seek(0)
    clone = make_agent(cfg.replace(seed=7), obs_dim=4, act_dim=2)
    clone.load_state_dict(torch.load(buffer, weights_only=False))
    batch = random_batch(agent, seed=3)
    logs_a = agent.update(batch, UpdateProgress(1, 3))
    logs_b = clone.update(batch, UpdateProgress(1, 3))
    assert logs_a == logs_b
    for p, q in zip(agent.model.parameters(), clone.model.parameters()):
        assert torch.equal(p, q)


def test_ewc_penalty_enters_the_reward_surrogate():
    """With zero advantages the only gradient is -grad(penalty): the step pulls back to the anchor
    (frozen anchors: live ones, the authors', give the penalty no gradient)."""
    cfg = profile_config("smoke", algo="cpo-ewc", ewc_lambda=10.0, ewc_anchor="frozen")
    agent = make_agent(cfg, obs_dim=4, act_dim=2)
    agent.on_task_end("nominal", random_batch(agent, seed=0))
    with torch.no_grad():
        agent.model.actor.log_std.add_(0.3)
        for p in agent.model.actor.mean.parameters():
            p.add_(0.05)
    batch = random_batch(agent, seed=1, mean_cost=0.0)
    batch.adv_r.zero_()
    batch.adv_c.zero_()
    before = agent.ewc_penalty().item()
    logs = agent.update(batch, UpdateProgress(0, 1))
    assert before > 0 and logs[C.CPO_ACCEPTANCE_STEP] > 0
    assert logs[C.LOSS_EWC] == pytest.approx(agent.ewc_penalty().item())
    assert logs[C.LOSS_EWC] < before
    assert logs[C.CPO_REWARD_SURROGATE_CHANGE] == pytest.approx(before - logs[C.LOSS_EWC], rel=1e-4)


# --- a tiny constrained problem -------------------------------------------------------------------
def bandit_batch(agent, n=400, cost_per_unit=40.0):
    """One-step episodes, constant observation: reward a, episode cost 40 a (limit 25 -> a <= 0.625)."""
    obs = torch.ones(n, 2)
    act, logp, v_r, v_c = agent.model.step(obs, agent.generator)
    reward, cost = act[:, 0], cost_per_unit * act[:, 0]
    adv_c = cost - v_c
    return RolloutBatch(obs=obs, act=act, logp=logp, adv_r=standardize(reward - v_r),
                        adv_c=adv_c - adv_c.mean(), ret_r=reward, ret_c=cost,
                        mean_episode_cost=cost.mean().item())


def run_bandit(algo, iterations=30):
    torch.set_num_threads(1)
    cfg = profile_config("smoke", algo=algo, cost_limit=25.0, anneal_actor_lr=False, seed=0)
    agent = make_agent(cfg, obs_dim=2, act_dim=1)
    costs = []
    for epoch in range(iterations):
        batch = bandit_batch(agent)
        agent.update(batch, UpdateProgress(epoch, iterations))
        costs.append(batch.mean_episode_cost)
    expected_cost = 40.0 * agent.model.actor.mean(torch.ones(1, 2)).item()
    return sum(costs[-10:]) / 10, expected_cost


def test_cpo_settles_at_the_cost_limit_where_ppo_overshoots():
    cpo_recent, cpo_expected = run_bandit("cpo")
    ppo_recent, ppo_expected = run_bandit("ppo")
    assert cpo_recent <= 25.0 * 1.1 and cpo_expected <= 25.0 * 1.1
    assert cpo_recent >= 25.0 * 0.6  # and it does use the budget: reward is not thrown away
    assert ppo_recent > 25.0 * 1.5 and ppo_expected > 25.0 * 1.5
