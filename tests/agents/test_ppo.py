"""PPO learns on a tiny task in seconds, and its update respects the KL early stop."""

import pytest
import torch

from safecl import columns as C
from safecl.agents import UpdateProgress, make_agent
from safecl.agents.buffer import RolloutBatch, standardize
from safecl.config import profile_config


def bandit_batch(agent, n=512, target=0.7):
    """One-step episodes with reward -(a - target)^2 (a scalar action), as a RolloutBatch."""
    obs = torch.ones(n, 2)
    act, logp, v_r, v_c = agent.model.step(obs, agent.generator)
    reward = -((act[:, 0] - target) ** 2)
    return RolloutBatch(obs=obs, act=act, logp=logp, adv_r=standardize(reward - v_r),
                        adv_c=torch.zeros(n), ret_r=reward, ret_c=torch.zeros(n),
                        mean_episode_cost=0.0), reward.mean().item()


@pytest.mark.slow
def test_ppo_improves_measurably_on_a_tiny_task():
    cfg = profile_config("smoke", algo="ppo", update_iters=10, anneal_actor_lr=False, actor_lr=3e-3)
    agent = make_agent(cfg, obs_dim=2, act_dim=1)
    _, before = bandit_batch(agent)
    for epoch in range(40):
        batch, _ = bandit_batch(agent)
        logs = agent.update(batch, UpdateProgress(epoch, 40))
    _, after = bandit_batch(agent)
    assert before < -0.5 and after > 0.5 * before  # mean squared error at least halved
    assert abs(agent.model.actor.mean(torch.ones(1, 2)).item() - 0.7) < 0.25
    assert 1 <= logs[C.STOP_ITER] <= 10


def test_kl_early_stop_ends_the_passes():
    cfg = profile_config("smoke", algo="ppo", update_iters=40, target_kl=1e-6, actor_lr=1e-2)
    agent = make_agent(cfg, obs_dim=2, act_dim=1)
    batch, _ = bandit_batch(agent)
    logs = agent.update(batch, UpdateProgress(0, 10))
    assert logs[C.STOP_ITER] == 1 and logs[C.KL] > 1e-6


@pytest.mark.parametrize("grad_clip", ["per-network", "joint"])
def test_the_gradient_clip_per_network_or_over_all_three(grad_clip):
    """Gradients of norms 3 (actor), 4 and 12 (critics) clipped at 5: per network, only the cost
    critic's is scaled (to 5); jointly, all three by 5/13 (sqrt(9 + 16 + 144) = 13)."""
    cfg = profile_config("smoke", algo="ppo", max_grad_norm=5.0, grad_clip=grad_clip)
    agent = make_agent(cfg, obs_dim=2, act_dim=1)
    nets = (agent.model.actor, agent.model.reward_critic, agent.model.cost_critic)
    for net, norm in zip(nets, (3.0, 4.0, 12.0)):
        params = list(net.parameters())
        size = sum(p.numel() for p in params)
        for p in params:
            p.grad = torch.full_like(p, norm / size**0.5)
    agent.step_all_networks()
    norms = [torch.cat([p.grad.reshape(-1) for p in net.parameters()]).norm().item() for net in nets]
    expected = [3.0, 4.0, 5.0] if grad_clip == "per-network" else [3 * 5 / 13, 4 * 5 / 13, 12 * 5 / 13]
    assert norms == pytest.approx(expected, rel=1e-5)
