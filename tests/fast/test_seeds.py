"""The seed batch (:mod:`safecl.fast.seeds`) against the single-seed fast path it batches.

Each seed trained inside a batch of three must take the update it takes alone through
:meth:`FastPPO.minibatch_passes <safecl.fast.ppo.FastPPO.minibatch_passes>` from the same state:
the same minibatches (its own generator's draws), the same number of Adam steps and passes, the
same KL early stop, the same parameters and moments to float rounding. The sizes are the
study's: observation and action dimensions of HalfCheetah (17, 6) and Ant (27, 8), 64-64
networks, minibatches of 64, an epoch of 2,000 rows (31 full minibatches and a ragged one).

Tolerance: rtol = atol = 1e-5 on parameters and first moments after an epoch's passes (the
second moments, of the gradients' squares' size, with atol 1e-9). The batched step performs the
same float32 operations per seed as the single-seed step, but its matrix products and
reductions run over stacks of S networks and may be split differently among threads, so a
gradient may differ in its last bit; such a difference moves a parameter by about lr x 1e-7 a
step, and after the hundreds of steps of an epoch the two agree to within a few 1e-7 (one
thread: bit for bit). An error of the batching itself (another seed's rows, a step too many or
too few, a mask that lets a stopped seed move) moves parameters by about lr = 3e-4 per step,
far above 1e-5.
"""

from __future__ import annotations

import warnings

import pytest
import torch
from test_fast_path import _assert_same_agents

from safecl.agents import UpdateProgress, make_agent
from safecl.agents.buffer import RolloutBatch
from safecl.config import profile_config
from safecl.fast.ppo import pack_minibatch_columns, ppo_minibatch_update_
from safecl.fast.seeds import SeedBatch, seed_minibatch_update_
from safecl.fast.steps import AdamState

SEEDS = (0, 1, 2)
ROBOTS = {"halfcheetah": (17, 6), "ant": (27, 8)}
SEED_BATCHES = ((0.3, 0.0), (1.0, 0.1), (3.0, 0.3))
"""Each seed's (advantage scale, tilt) for :func:`_batch`: different, so that the seeds' KL
grows at different rates and their early stops fire at different passes. Each test's
``target_kl`` lies at least 5% away from every KL its seeds measure after a pass, so that
float rounding cannot move a stop."""
TOL = 1e-5
PROGRESS = UpdateProgress(3, 10)
"""An epoch after the first: the annealed actor learning rate is not the initial one."""


def _config(algo, backend="fast", **overrides):
    values = dict(algo=algo, compute_backend=backend, hidden_sizes=(64, 64), minibatch_size=64,
                  update_iters=8, target_kl=0.02, actor_lr=3e-4, ewc_anchor="frozen")
    return profile_config("smoke", **{**values, **overrides})


def _batch(agent, obs_dim, seed, scale=1.0, tilt=0.0, n=2000):
    """A batch drawn from ``agent``'s policy, advantages (reward and cost) scaled by ``scale``.

    The behaviour log-probabilities are the policy's plus noise plus ``tilt`` times the
    (unscaled) reward advantage: the more tilted against the advantage the starting ratios, the
    faster PPO's steps move the policy. (Adam's steps do not grow with the advantage's scale,
    but the scale sets the surrogate's weight against the EWC penalty's.)
    """
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, obs_dim, generator=g)
    act, logp, _, _ = agent.model.step(obs, g)
    noise, adv_r, adv_c, ret_r, ret_c = (torch.randn(n, generator=g) for _ in range(5))
    step_cost = (torch.rand(n, generator=g) < 0.3).float()
    return RolloutBatch(obs, act, logp + 0.05 * noise + tilt * adv_r, scale * adv_r, scale * adv_c,
                        ret_r, ret_c, mean_episode_cost=30.0, cost=step_cost)


def _agents(cfg, robot):
    """One agent per seed; with EWC, a memory of two tasks anchored at different parameters."""
    obs_dim, act_dim = ROBOTS[robot]
    agents = [make_agent(cfg.replace(seed=seed), obs_dim, act_dim) for seed in SEEDS]
    for seed, agent in zip(SEEDS, agents):
        if agent.ewc is not None:
            batch = _batch(agent, obs_dim, 100 + seed, n=500)
            agent.on_task_end("nominal", batch)
            with torch.no_grad():
                for p in agent.model.actor.parameters():
                    p.add_(0.03)
            agent.on_task_end("back", batch)
    return agents


def _advantage(agent, batch):
    """What :meth:`PPO.update <safecl.agents.ppo.PPO.update>` does before its passes: set the
    actor's annealed learning rate, compute the advantage (PPO-Lagrangian: after its multiplier's step)."""
    lr = agent.actor_learning_rate(PROGRESS)
    for group in agent.actor_opt.param_groups:
        group["lr"] = lr
    return agent.policy_advantage(batch)[0]


def _alone_and_together(algo, robot, backend="fast", **overrides):
    """Three seeds updated alone (the single-seed fast path) and as one seed batch, from the same
    states and batches: (results alone, results together, agents alone, agents together)."""
    cfg = _config(algo, **overrides)
    alone, together = _agents(cfg, robot), _agents(cfg.replace(compute_backend=backend), robot)
    obs_dim = ROBOTS[robot][0]
    batches = [_batch(agent, obs_dim, 10 + seed, *shape)
               for seed, agent, shape in zip(SEEDS, alone, SEED_BATCHES)]
    results_alone = [agent.minibatch_passes(batch, _advantage(agent, batch), PROGRESS)
                     for agent, batch in zip(alone, batches)]
    seed_batch = SeedBatch(together)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # compiled: no fallback to eager
        results_together = seed_batch.minibatch_passes(
            batches, [_advantage(agent, batch) for agent, batch in zip(together, batches)], PROGRESS)
    return results_alone, results_together, alone, together


def _assert_same_updates(results_alone, results_together, alone, together):
    for (sums_a, steps_a, passes_a, kl_a), (sums_t, steps_t, passes_t, kl_t) in zip(
            results_alone, results_together, strict=True):
        assert (steps_t, passes_t) == (steps_a, passes_a)
        assert kl_t == pytest.approx(kl_a, rel=TOL)
        assert sums_t.keys() == sums_a.keys()
        for key, value in sums_a.items():
            assert sums_t[key] == pytest.approx(value, rel=TOL, abs=1e-6), key
    for agent_alone, agent_together in zip(alone, together):
        _assert_same_agents(agent_alone, agent_together, rtol=TOL, atol=TOL)
        # each seed drew its permutations from its own generator, as many as alone
        assert torch.equal(agent_together.generator.get_state(), agent_alone.generator.get_state())


def test_each_seed_of_a_batch_of_three_takes_the_update_it_takes_alone():
    """PPO+EWC with frozen anchors (a two-task memory) at HalfCheetah's sizes, the seeds' KL
    stopping after different passes: the stopped seeds wait while the others go on, and the
    last runs every pass."""
    results_alone, results_together, alone, together = _alone_and_together(
        "ppo-ewc", "halfcheetah", update_iters=3, target_kl=0.03)
    _assert_same_updates(results_alone, results_together, alone, together)
    passes = [result[2] for result in results_alone]
    assert len(set(passes)) == 3 and max(passes) == 3  # three different stops, one at the end
    assert all(result[0]["ewc"] > 0 for result in results_together)


@pytest.mark.slow
@pytest.mark.parametrize("algo, robot, overrides", [
    ("ppo", "halfcheetah", {"target_kl": 0.017}), ("ppo", "ant", {"target_kl": 0.02}),
    ("ppo-ewc", "ant", {"target_kl": 0.035}),
    ("safe-ewc", "halfcheetah", {"target_kl": 0.03}), ("safe-ewc", "ant", {"target_kl": 0.035}),
    ("ppo-lag", "halfcheetah", {"target_kl": 0.017}), ("ppo-lag", "ant", {"target_kl": 0.02}),
    ("ppo-lag-ewc", "halfcheetah", {"target_kl": 0.03, "grad_clip": "joint", "max_grad_norm": 0.5}),
    ("ppo-ewc", "halfcheetah", {"target_kl": 0.017, "ewc_anchor": "live"}),
    ("cppo-pid", "halfcheetah", {"target_kl": 0.017}),
])
def test_seed_batches_of_the_ppo_family_take_each_seeds_own_update(algo, robot, overrides):
    """PPO, PPO+EWC, Safe EWC, PPO-Lagrangian (and with EWC, clipped jointly), at both robots'
    sizes; live anchors (an EWC penalty without gradient) too; CPPO-PID (its PID multiplier). The seeds stop at different
    passes (8 at most)."""
    results_alone, results_together, alone, together = _alone_and_together(algo, robot, **overrides)
    _assert_same_updates(results_alone, results_together, alone, together)
    assert len({result[2] for result in results_alone}) > 1  # the mask is used


@pytest.mark.slow
def test_a_compiled_seed_batch_takes_each_seeds_own_update():
    """The compiled seed step (four minibatches per call, one graph whatever the mask) against
    the single-seed eager path; compiled kernels round differently, within the same tolerance.
    A fallback to eager would warn, which :func:`_alone_and_together` turns into an error."""
    results_alone, results_together, alone, together = _alone_and_together(
        "safe-ewc", "halfcheetah", backend="compiled", update_iters=3, target_kl=0.03)
    assert all(agent.compiled for agent in together)
    _assert_same_updates(results_alone, results_together, alone, together)


def _stacked_step_inputs(joint=False):
    """Three HalfCheetah-sized PPO+EWC agents' flat states stacked, a minibatch of 64 rows per
    seed and its Adam scalars: the inputs of one :func:`seed_minibatch_update_` (and of each
    seed's own :func:`ppo_minibatch_update_`)."""
    cfg = _config("ppo-ewc", **({"grad_clip": "joint", "max_grad_norm": 0.5} if joint else {}))
    agents = _agents(cfg, "halfcheetah")
    mbs, schedules, ewcs = [], [], []
    for seed, agent in zip(SEEDS, agents):
        agent.flat_actor.adam.load()
        agent.critic_pair.adam.load()
        batch = _batch(agent, 17, 10 + seed, *SEED_BATCHES[seed], n=64)
        mbs.append(pack_minibatch_columns(batch, batch.adv_r))
        schedules.append(torch.cat([agent.flat_actor.adam.schedule(1e-3 * (seed + 1), 1),
                                    agent.critic_pair.adam.schedule(1e-3, 1)], 1)[0])
        ewcs.append(agent.flat_actor.ewc_terms(agent.ewc))
    actor = AdamState(*(torch.stack(parts) for parts in zip(*(a.flat_actor.adam.state for a in agents))))
    critics = AdamState(*(torch.stack(parts) for parts in zip(*(a.critic_pair.adam.state for a in agents))))
    ewc = type(ewcs[0])(*(torch.stack(parts) for parts in zip(*ewcs)))
    return agents, torch.stack(mbs), torch.stack(schedules), actor, critics, ewc


def _clone(state):
    return type(state)(*(x.clone() for x in state))


@pytest.mark.parametrize("joint", [False, True])
def test_one_seed_batched_step_is_each_seeds_own_step(joint):
    """One minibatch step of three seeds at once, each with its own rows, learning rate and EWC
    quadratic, against :func:`ppo_minibatch_update_` on each seed alone (per-network and joint clip)."""
    agents, mb, schedule, actor, critics, ewc = _stacked_step_inputs(joint)
    settings = agents[0].step_settings()
    losses = seed_minibatch_update_(mb, schedule, torch.ones(3, dtype=torch.bool), actor, critics,
                                    ewc, settings)
    for s, agent in enumerate(agents):
        alone_actor, alone_critics = _clone(agent.flat_actor.adam.state), _clone(agent.critic_pair.adam.state)
        alone_ewc = type(ewc)(*(x[s] for x in ewc))
        alone_losses = ppo_minibatch_update_(mb[s], schedule[s], alone_actor, alone_critics, alone_ewc,
                                             settings)
        torch.testing.assert_close(losses[s], alone_losses, rtol=1e-6, atol=1e-7)
        for batched, single in zip([*actor, *critics], [*alone_actor, *alone_critics]):
            torch.testing.assert_close(batched[s], single, rtol=1e-6, atol=1e-8)
        assert not torch.equal(alone_actor.theta, agent.flat_actor.adam.theta)  # it stepped


def test_each_seeds_critics_are_clipped_on_their_norms_alone_bit_for_bit():
    """The critics' clip (:func:`seed_clip_critic_gradients`) against :func:`clip_grad_norms` of
    each seed's pair alone, on one thread: equal bit for bit, for gradients whose norms straddle
    max_norm (where a last-bit difference in the norm would change the clip). Summing the layers'
    squares over all 2S critics at once (one reduction over an ``(L, 2S)`` block) rounds some
    seeds' norms differently; this is the test that caught it."""
    from safecl.fast.seeds import seed_clip_critic_gradients
    from safecl.fast.steps import clip_grad_norms

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        g = torch.Generator().manual_seed(5)
        shapes = [(64, 17), (64,), (64, 64), (64,), (1, 64), (1,)]
        for trial in range(200):
            seeds = 1 + trial % 5
            scale = torch.rand(2 * seeds, generator=g) * 4.0  # norms from 0 to ~2.4 max_norm
            blocks = [torch.randn(2 * seeds, *shape, generator=g) * scale.view(-1, *[1] * len(shape)) / 10
                      for shape in shapes]
            batched = seed_clip_critic_gradients(blocks, 1.0, seeds)
            for s in range(seeds):
                alone = clip_grad_norms([b[2 * s : 2 * s + 2].clone() for b in blocks], 1.0)
                assert all(torch.equal(x[2 * s : 2 * s + 2], y) for x, y in zip(batched, alone))
    finally:
        torch.set_num_threads(threads)


def test_a_stopped_seed_takes_no_step_while_the_others_go_on():
    """The mask: seed 1 inactive keeps its parameters and both moments bit for bit, and the active
    seeds take exactly the step they take with every seed active."""
    agents, mb, schedule, actor, critics, ewc = _stacked_step_inputs()
    settings = agents[0].step_settings()
    before = [_clone(actor), _clone(critics)]
    all_on = [_clone(actor), _clone(critics)]
    seed_minibatch_update_(mb, schedule, torch.ones(3, dtype=torch.bool), *all_on, ewc, settings)
    seed_minibatch_update_(mb, schedule, torch.tensor([True, False, True]), actor, critics, ewc,
                           settings)
    for masked, stepped, old in zip([*actor, *critics], [*all_on[0], *all_on[1]],
                                    [*before[0], *before[1]]):
        assert torch.equal(masked[1], old[1])
        assert not torch.equal(stepped[1], old[1])  # with the mask on, seed 1 would have moved
        assert torch.equal(masked[[0, 2]], stepped[[0, 2]])


def test_a_seed_batch_takes_fast_agents_that_differ_in_their_seed_only():
    fast = [make_agent(_config("ppo").replace(seed=seed), 17, 6) for seed in SEEDS]
    assert len(SeedBatch(fast)) == 3
    with pytest.raises(ValueError, match="seed only"):
        SeedBatch([fast[0], make_agent(_config("ppo", clip_ratio=0.1, seed=1), 17, 6)])
    with pytest.raises(ValueError, match="seed only"):
        SeedBatch([fast[0], make_agent(_config("ppo-lag", seed=1), 17, 6)])
    with pytest.raises(ValueError, match="FastPPO"):
        SeedBatch([make_agent(_config("ppo", backend="plain"), 17, 6)])
    remote = make_agent(_config("ppo", processes=2), 17, 6)
    try:
        with pytest.raises(ValueError, match="processes"):
            SeedBatch([remote])
    finally:
        remote.close()
    batch = SeedBatch(fast[:2])
    batches = [_batch(agent, 17, seed, n=n) for agent, seed, n in zip(fast, SEEDS, (300, 200))]
    with pytest.raises(ValueError, match="same number of rows"):
        batch.minibatch_passes(batches, [b.adv_r for b in batches], PROGRESS)
