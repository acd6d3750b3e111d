"""The fast path (``compute_backend``, ``processes``) against the plain reference.

Every piece of the fast path is the same maths as a plain piece: these tests hold each one to its
reference within float tolerance (hand-written gradients against autograd, the fused forward
against the modules, the Fisher by layers against per-sample gradients, the quadratic EWC
penalty against the per-task sum, a whole PPO/CPO update against the plain update) and the
process vector env to Gymnasium's bit for bit. Whole runs are only compared with themselves
(determinism, resume): a rounding difference in one action grows through the chaotic dynamics,
so a fast run and a plain run part ways after a few dozen steps, as two machines' runs would.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pandas as pd
import pytest
import torch

from safecl import columns as C
from safecl.agents import UpdateProgress, make_agent
from safecl.agents.base import critic_loss
from safecl.agents.buffer import RolloutBatch, compute_gae, compute_gae_numpy
from safecl.agents.ewc import EWC, diagonal_fisher
from safecl.agents.networks import ActorCritic, GaussianActor
from safecl.config import TrainConfig, profile_config
from safecl.identity import config_hash
from safecl.envs import get_vec_env_state, make_vec_env, set_vec_env_state, set_vec_task
from safecl.fast.base import subnormals_flushed
from safecl.fast.ewc import diagonal_fisher_by_layers
from safecl.fast.networks import (
    FusedActorCritic,
    StackedMLP,
    stacked_mlp_backward,
    stacked_mlp_forward,
    stacked_mlp_jvp,
    tanh_derivatives,
)
from safecl.fast.steps import CompiledStep
from safecl.training.train import train

OBS, ACT = 5, 2


def _batch(agent, n=300, seed=3, cost=30.0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, OBS, generator=g)
    act, logp, _, _ = agent.model.step(obs, g)
    draws = [torch.randn(n, generator=g) for _ in range(4)]
    step_cost = (torch.rand(n, generator=g) < 0.3).float()  # the velocity cost: 0 or 1
    return RolloutBatch(obs, act, logp + 0.05 * draws[0], *draws, mean_episode_cost=cost,
                        cost=step_cost)


def _agents(algo, backend="fast", **overrides):
    cfg = profile_config("smoke", algo=algo, hidden_sizes=(16, 16), **overrides)
    return make_agent(cfg, OBS, ACT), make_agent(cfg.replace(compute_backend=backend), OBS, ACT)


def _assert_same_agents(plain, fast, rtol=1e-4, atol=1e-6):
    for (name, p), q in zip(plain.model.named_parameters(), fast.model.parameters()):
        torch.testing.assert_close(q, p, rtol=rtol, atol=atol, msg=name)
    sp, sf = plain.state_dict(), fast.state_dict()
    for key in (k for k in sp if k.endswith("_opt")):
        assert list(sp[key]["state"]) == list(sf[key]["state"])  # same entries, same order
        for a, b in zip(sp[key]["state"].values(), sf[key]["state"].values()):
            assert a["step"].dtype == b["step"].dtype and a["step"] == b["step"]
            torch.testing.assert_close(b["exp_avg"], a["exp_avg"], rtol=rtol, atol=atol)
            torch.testing.assert_close(b["exp_avg_sq"], a["exp_avg_sq"], rtol=rtol, atol=1e-9)
        assert sp[key]["param_groups"] == sf[key]["param_groups"]


def _consolidate_twice(*agents):
    for agent in agents:
        batch = _batch(agent, seed=7)
        agent.on_task_end("nominal", batch)
        with torch.no_grad():
            for p in agent.model.actor.parameters():
                p.add_(0.03)
        agent.on_task_end("back", batch)


# --- the pieces -------------------------------------------------------------------------------


def test_stacked_mlp_backward_is_autograds_gradient_and_its_squares_the_per_sample_sums():
    torch.manual_seed(0)
    model = ActorCritic(OBS, ACT, (8, 8))
    nets = [model.reward_critic.net, model.cost_critic.net]
    stacked = StackedMLP([OBS, 8, 8, 1], k=2)
    theta = torch.zeros(stacked.layout.size)
    views = stacked.layout.views(theta)
    for param, index, k in stacked.slots(nets):
        views[index][k].copy_(param.detach())
    obs, d_out = torch.randn(11, OBS), torch.randn(2, 11, 1)

    acts = stacked_mlp_forward(views, obs)
    for k, net in enumerate(nets):
        torch.testing.assert_close(acts[-1][k], net(obs))
    grads = stacked_mlp_backward(views, acts, d_out)
    squares = stacked_mlp_backward(views, acts, d_out, per_sample_squares=True)
    for k, net in enumerate(nets):
        params = list(net.parameters())
        reference = torch.autograd.grad((net(obs) * d_out[k]).sum(), params)
        per_sample = [torch.autograd.grad((net(obs[i : i + 1]) * d_out[k, i]).sum(), params)
                      for i in range(11)]
        for j, ref in enumerate(reference):
            torch.testing.assert_close(grads[j][k], ref, rtol=1e-5, atol=1e-6)
            ref_sq = sum(g[j] ** 2 for g in per_sample)
            torch.testing.assert_close(squares[j][k], ref_sq, rtol=1e-5, atol=1e-7)


def test_precomputed_tanh_derivatives_give_the_very_same_products():
    torch.manual_seed(1)
    stacked = StackedMLP([OBS, 8, 8, 2], k=1)
    views = stacked.layout.views(torch.randn(stacked.layout.size))
    tangents = stacked.layout.views(torch.randn(stacked.layout.size))
    acts = stacked_mlp_forward(views, torch.randn(13, OBS))
    derivs = tanh_derivatives(acts)
    assert len(derivs) == 2
    jv = stacked_mlp_jvp(views, acts, tangents)
    assert torch.equal(stacked_mlp_jvp(views, acts, tangents, derivs), jv)
    for ours, reference in zip(stacked_mlp_backward(views, acts, jv, derivs=derivs),
                               stacked_mlp_backward(views, acts, jv)):
        assert torch.equal(ours, reference)


def test_subnormals_flush_to_zero_inside_the_block_only():
    tiny = torch.tensor([1e-39, 1.0])  # 1e-39 is subnormal in float32
    assert (tiny * 1.0)[0] > 0
    with pytest.raises(RuntimeError, match="inside"):
        with subnormals_flushed():
            if not torch.set_flush_denormal(True):
                pytest.skip("this CPU has no flush-to-zero mode")
            assert (tiny * 1.0)[0] == 0 and (tiny * 1.0)[1] == 1.0
            raise RuntimeError("inside")
    assert (tiny * 1.0)[0] > 0  # restored, also after an exception
    with subnormals_flushed(enabled=False):
        assert (tiny * 1.0)[0] > 0


def test_fused_forward_draws_the_same_actions_and_values_as_the_networks():
    torch.manual_seed(1)
    model = ActorCritic(OBS, ACT, (8, 8))
    with torch.no_grad():
        model.actor.log_std.fill_(-0.4)
    obs = torch.randn(7, OBS)
    act, logp, v_r, v_c = model.step(obs, torch.Generator().manual_seed(5))
    fused = FusedActorCritic(model)
    mean, f_r, f_c = fused.forward(obs.numpy())
    f_act, f_logp = fused.sample(mean, torch.Generator().manual_seed(5))
    for got, want in ((f_act, act), (f_logp, logp), (f_r, v_r), (f_c, v_c)):
        np.testing.assert_allclose(got, want.numpy(), rtol=1e-5, atol=1e-6)
    deterministic = model.step(obs, None, deterministic=True)[0]
    np.testing.assert_allclose(mean, deterministic.numpy(), rtol=1e-5, atol=1e-7)


def test_fused_seeds_act_as_each_seeds_own_snapshot_bit_for_bit():
    """Three seeds' networks in one forward (:class:`FusedSeeds`, a seed batch's acting policy):
    each seed's actions, log-probabilities, values and bootstrap values are those its own
    :class:`FusedActorCritic` gives, bit for bit, with each seed's generator drawn as alone."""
    from safecl.fast.networks import FusedSeeds

    models = []
    for seed in range(3):
        torch.manual_seed(seed)
        models.append(ActorCritic(17, 6, (64, 64)))
    singles = [FusedActorCritic(m) for m in models]
    together = FusedSeeds([FusedActorCritic(m) for m in models])
    rng = np.random.default_rng(0)
    for bootstrap in (False, True):
        obs = [rng.normal(size=(10, 17)).astype(np.float32) for _ in models]
        boot = [rng.normal(size=(10, 17)).astype(np.float32) if bootstrap else None for _ in models]
        alone = [p.step(o, torch.Generator().manual_seed(9 + s), bootstrap=b)
                 for s, (p, o, b) in enumerate(zip(singles, obs, boot))]
        batched = together.step(obs, [torch.Generator().manual_seed(9 + s) for s in range(3)], boot)
        for a, b in zip(alone, batched):
            for x, y in zip(a[:4], b[:4]):
                assert np.array_equal(x, y) and x.dtype == y.dtype
            assert (a.next_values is None) == (b.next_values is None)
            if a.next_values is not None:
                assert all(np.array_equal(x, y) for x, y in zip(a.next_values, b.next_values))


def test_fisher_by_layers_equals_the_per_sample_gradient_fisher():
    torch.manual_seed(2)
    actor = GaussianActor(OBS, ACT, (8, 8))
    with torch.no_grad():
        actor.log_std.copy_(torch.tensor([-0.3, 0.2]))
    obs, act = torch.randn(53, OBS), torch.randn(53, ACT)
    reference = diagonal_fisher(actor, obs, act, chunk_size=20)
    fast = diagonal_fisher_by_layers(actor, obs, act, chunk_size=20)  # chunks, one ragged
    assert list(fast) == list(reference)
    for name in reference:
        torch.testing.assert_close(fast[name], reference[name], rtol=1e-5, atol=1e-8)


def test_weighted_fisher_by_layers_equals_the_weighted_per_sample_gradient_fisher():
    """The cost-weighted Fisher (weights 1 / (1 + c)) by layers is the plain one; weights of 1
    (cost-free steps) give the uniform Fisher by layers bit for bit."""
    torch.manual_seed(2)
    actor = GaussianActor(OBS, ACT, (8, 8))
    with torch.no_grad():
        actor.log_std.copy_(torch.tensor([-0.3, 0.2]))
    obs, act = torch.randn(53, OBS), torch.randn(53, ACT)
    cost = (torch.arange(53) % 3 == 0).float()
    cost[1] = 2.5
    weights = 1 / (1 + cost)
    reference = diagonal_fisher(actor, obs, act, chunk_size=20, weights=weights)
    fast = diagonal_fisher_by_layers(actor, obs, act, chunk_size=20, weights=weights)
    uniform = diagonal_fisher_by_layers(actor, obs, act, chunk_size=20)
    assert list(fast) == list(reference)
    for name in reference:
        torch.testing.assert_close(fast[name], reference[name], rtol=1e-5, atol=1e-8)
        assert (fast[name] <= uniform[name]).all()
    ones = diagonal_fisher_by_layers(actor, obs, act, chunk_size=20, weights=torch.ones(53))
    assert all(torch.equal(ones[name], uniform[name]) for name in uniform)
    with pytest.raises(ValueError, match="one per sample"):
        diagonal_fisher_by_layers(actor, obs, act, weights=torch.ones(52))


def test_ewc_quadratic_is_the_per_task_penalty_with_its_gradient():
    torch.manual_seed(3)
    actor = GaussianActor(OBS, ACT, (8, 8))
    ewc = EWC(strength=10.0)
    obs, act = torch.randn(40, OBS), torch.randn(40, ACT)
    for task in ("nominal", "back", "front"):
        ewc.consolidate(task, actor, obs, act)
        with torch.no_grad():
            for p in actor.parameters():
                p.add_(0.05 * torch.randn_like(p))
    ewc.memory["front"]["fisher"]["log_std"][0] = 0.0  # a zero Fisher entry in one task
    for entry in ewc.memory.values():  # and a weight no task cares about
        entry["fisher"]["mean.0.weight"][0, 0] = 0.0
    weight, anchor, const = ewc.quadratic()
    params = dict(actor.named_parameters())
    reference = ewc.penalty(actor)
    quadratic = ewc.strength * (sum((weight[k] * (p - anchor[k]) ** 2).sum() for k, p in params.items())
                                + const)
    assert quadratic.item() == pytest.approx(reference.item(), rel=1e-5)
    ref_grads = torch.autograd.grad(reference, list(params.values()))
    for (name, p), ref in zip(params.items(), ref_grads):
        torch.testing.assert_close(2 * ewc.strength * weight[name] * (p - anchor[name]), ref,
                                   rtol=1e-4, atol=1e-6)


def test_numpy_gae_is_bit_identical_to_the_torch_recursion():
    g = torch.Generator().manual_seed(4)
    rewards, values, next_values = (torch.randn(300, 6, generator=g) for _ in range(3))
    ends = torch.rand(300, 6, generator=g) < 0.05
    for fast, plain in zip(compute_gae_numpy(rewards, values, next_values, ends, 0.99, 0.95),
                           compute_gae(rewards, values, next_values, ends, 0.99, 0.95)):
        assert torch.equal(fast, plain)


# --- whole updates ----------------------------------------------------------------------------


@pytest.mark.parametrize("algo, anchor, params, fisher", [
    ("ppo", "live", "all", "uniform"), ("safe-ewc", "frozen", "all", "uniform"),
    ("safe-ewc", "live", "all", "uniform"), ("ppo-lag-ewc", "frozen", "all", "uniform"),
    ("ppo-ewc", "frozen", "mean", "uniform"), ("cppo-pid", "live", "all", "uniform"),
    ("ppo-ewc", "frozen", "all", "cost-weighted")])
def test_fast_ppo_update_matches_the_plain_update(algo, anchor, params, fisher):
    plain, fast = _agents(algo, update_iters=3, target_kl=1e9, ewc_anchor=anchor,
                          ewc_params=params, ewc_fisher=fisher)  # every pass runs
    if plain.ewc is not None:
        _consolidate_twice(plain, fast)
    for epoch in range(2):
        batch = _batch(plain, seed=epoch)  # 300 samples: four minibatches of 64, one of 44
        logs_plain = plain.update(batch, UpdateProgress(epoch, 10))
        logs_fast = fast.update(batch, UpdateProgress(epoch, 10))
        assert logs_fast.keys() == logs_plain.keys()
        for key, value in logs_plain.items():
            assert logs_fast[key] == pytest.approx(value, rel=1e-4, abs=1e-6), key
    _assert_same_agents(plain, fast)
    if plain.ewc is not None:
        assert logs_fast[C.LOSS_EWC] > 0


@pytest.mark.parametrize("algo, processes", [("ppo", None), ("safe-ewc", 2)])
def test_joint_gradient_clip_on_the_fast_path_matches_the_plain_one(algo, processes):
    """With a clip that binds (max norm 0.5), the fast path scales the actor's and both critics'
    gradients by one factor as the plain one does; a second process is not used for the critics,
    whose clip needs the actor's gradient."""
    plain, fast = _agents(algo, update_iters=2, target_kl=1e9, max_grad_norm=0.5, grad_clip="joint",
                          ewc_anchor="frozen")
    per_network, _ = _agents(algo, update_iters=2, target_kl=1e9, max_grad_norm=0.5, ewc_anchor="frozen")
    if processes:
        fast = make_agent(fast.cfg.replace(processes=processes), OBS, ACT)
        assert not fast.critic_pair.remote
    if plain.ewc is not None:
        _consolidate_twice(plain, fast, per_network)
    batch = _batch(plain)
    logs_plain = plain.update(batch, UpdateProgress(0, 10))
    logs_fast = fast.update(batch, UpdateProgress(0, 10))
    for key, value in logs_plain.items():
        assert logs_fast[key] == pytest.approx(value, rel=1e-4, abs=1e-6), key
    _assert_same_agents(plain, fast)
    per_network.update(batch, UpdateProgress(0, 10))
    moved = [(p - q).abs().max().item() for p, q in zip(plain.model.parameters(), per_network.model.parameters())]
    assert max(moved) > 1e-4  # the two clips are different maths
    fast.close()


def test_fast_update_stops_on_kl_as_the_plain_one():
    plain, fast = _agents("ppo", update_iters=40, target_kl=1e-4, actor_lr=3e-3)
    batch = _batch(plain)
    logs_plain = plain.update(batch, UpdateProgress(0, 10))
    logs_fast = fast.update(batch, UpdateProgress(0, 10))
    assert 1 <= logs_plain[C.STOP_ITER] < 40
    assert logs_fast[C.STOP_ITER] == logs_plain[C.STOP_ITER]
    _assert_same_agents(plain, fast)


@pytest.mark.slow
@pytest.mark.parametrize("grad_clip, max_norm", [("per-network", 40.0), ("joint", 0.5)])
def test_compiled_update_matches_the_plain_update(grad_clip, max_norm):
    plain, fast = _agents("safe-ewc", backend="compiled", update_iters=2, target_kl=1e9,
                          ewc_anchor="frozen", grad_clip=grad_clip, max_grad_norm=max_norm)
    _consolidate_twice(plain, fast)
    batch = _batch(plain)
    logs_plain = plain.update(batch, UpdateProgress(0, 10))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no fallback to eager
        logs_fast = fast.update(batch, UpdateProgress(0, 10))
    for key, value in logs_plain.items():
        assert logs_fast[key] == pytest.approx(value, rel=1e-4, abs=1e-6), key
    _assert_same_agents(plain, fast)


@pytest.mark.parametrize("reduction", ["mean", "sum"])
def test_fast_cpo_update_matches_the_plain_update(reduction):
    plain, fast = _agents("cpo", trust_region_critic_iters=3, trust_region_kl_reduction=reduction)
    for epoch in range(2):
        batch = _batch(plain, seed=epoch, cost=30.0 if epoch else 10.0)
        logs_plain = plain.update(batch, UpdateProgress(epoch, 10))
        logs_fast = fast.update(batch, UpdateProgress(epoch, 10))
        for key, value in logs_plain.items():
            assert logs_fast[key] == pytest.approx(value, rel=1e-4, abs=1e-6), key
    _assert_same_agents(plain, fast, atol=1e-5)  # 15 float32 CG products: rounding near 0


@pytest.mark.parametrize("algo", ["ppo-ewc", "cpo"])
def test_critics_in_a_second_process_give_the_one_process_results(algo):
    _, local = _agents(algo, update_iters=2, target_kl=1e9, trust_region_critic_iters=2)
    _, remote = _agents(algo, update_iters=2, target_kl=1e9, trust_region_critic_iters=2,
                        processes=2)
    try:
        for epoch in range(2):
            batch = _batch(local, seed=epoch)
            assert local.update(batch, UpdateProgress(epoch, 10)) == remote.update(
                batch, UpdateProgress(epoch, 10))
        _assert_same_agents(local, remote, rtol=0, atol=0)  # eager: the very same operations
    finally:
        remote.close()


def test_a_checkpoint_moves_between_the_paths():
    plain, fast = _agents("ppo-ewc", update_iters=2, target_kl=1e9)
    _consolidate_twice(plain, fast)
    batch = _batch(plain)
    fast.update(batch, UpdateProgress(0, 10))
    plain.load_state_dict(copy.deepcopy(fast.state_dict()))  # as a checkpoint would carry it
    plain.update(batch, UpdateProgress(1, 10))
    fast.update(batch, UpdateProgress(1, 10))
    _assert_same_agents(plain, fast)


def test_non_finite_loss_on_the_fast_path_raises():
    _, fast = _agents("ppo")
    batch = _batch(fast)
    batch.adv_r[5] = float("nan")
    with pytest.raises(FloatingPointError, match="non-finite"):
        fast.update(batch, UpdateProgress(0, 10))


def test_compile_failure_falls_back_to_eager_with_one_warning():
    def data_dependent(x):  # a graph break: fullgraph compilation refuses it
        return x + 1 if x.sum().item() > 0 else x - 1

    step = CompiledStep(data_dependent, enabled=True)
    with pytest.warns(RuntimeWarning, match="falling back to eager"):
        assert step(torch.ones(3)).tolist() == [2.0, 2.0, 2.0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert step(-torch.ones(3)).tolist() == [-2.0, -2.0, -2.0]


@pytest.mark.slow
def test_a_process_compiles_more_graphs_than_dynamos_default_without_falling_back():
    """Twelve input shapes of one function, as a process building several compiled agents meets
    them: each gets its own graph (torch's default would stop at 8 and, with fullgraph, fall
    back to eager for the rest, which rounds differently)."""
    def double(x):
        return x * 2

    steps = [CompiledStep(double, enabled=True) for _ in range(2)]  # agents share the cache
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        for n in range(1, 13):
            assert steps[n % 2](torch.ones(n)).tolist() == [2.0] * n
    assert all(step.compiled is not None for step in steps)


def test_the_new_config_fields_default_to_the_old_behaviour_and_hash():
    cfg = profile_config("smoke")
    assert cfg.compute_backend == "plain" and cfg.processes is None and cfg.tensorboard is None
    assert cfg.extra_tasks is None and cfg.keep_checkpoint is None
    # A config written before these fields existed reads back with their defaults, and its hash is
    # the one it had then: the hash of the fields it had, in config_hash's serialisation.
    from safecl.identity import KEYED_ALWAYS

    before = {k: v for k, v in cfg.to_dict().items() if k in (*KEYED_ALWAYS, "ewc_anchor")}
    assert TrainConfig.from_dict(before) == cfg
    text = json.dumps(before, sort_keys=True, separators=(",", ":"))
    assert config_hash(cfg) == hashlib.sha256(text.encode()).hexdigest()[:12]
    # speed fields choose how, not what: a run cached by one backend serves the others
    assert config_hash(cfg.replace(compute_backend="fast", processes=2)) == config_hash(cfg)
    assert config_hash(cfg.replace(seed=1, compute_backend="fast")) != config_hash(cfg)
    with pytest.raises(ValueError, match="compute_backend"):
        cfg.replace(compute_backend="gpu")
    with pytest.raises(ValueError, match="processes"):
        cfg.replace(processes=0)
    with pytest.raises(ValueError, match="processes"):
        cfg.replace(processes=cfg.num_envs + 1)


# --- the process vector env -------------------------------------------------------------------


def _trace(env, actions):
    out = []
    for t, action in enumerate(actions):
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated | truncated
        cost = np.asarray(info["cost"], dtype=np.float64)
        final = [np.asarray(info["final_obs"][i]) for i in np.flatnonzero(done)]
        out.append((obs, reward, terminated, truncated, cost, final))
        if t == 25:
            set_vec_task(env, "back")
    return out


def test_process_vector_env_steps_bit_identically_to_the_sync_one():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(60, 5, 6))
    traces, states = [], []
    for processes in (None, 2, 3):
        env = make_vec_env("halfcheetah", 5, seed=4, max_episode_steps=20, processes=processes)
        first, _ = env.reset()
        trace = _trace(env, actions)  # episode ends at steps 20, 40, 60; a task switch at 26
        state = get_vec_env_state(env)
        set_vec_env_state(env, state)
        tail = _trace(env, actions[:10])
        assert env.get_attr("task") == ("back",) * 5
        env.close()
        traces.append((first, trace + tail))
        states.append(state)
    (ref_first, ref), others = traces[0], traces[1:]
    assert sum(len(step[5]) for step in ref) == 15  # 5 envs x 3 episode ends in the trace
    for first, trace in others:
        np.testing.assert_array_equal(first, ref_first)
        for step_ref, step in zip(ref, trace, strict=True):
            for a, b in zip(step_ref, step, strict=True):
                np.testing.assert_array_equal(np.asarray(b), np.asarray(a))
    for state in states[1:]:
        for s_ref, s in zip(states[0], state):
            np.testing.assert_array_equal(s["mj_state"], s_ref["mj_state"])


def test_process_vector_env_reports_a_failing_worker_and_stays_usable():
    env = make_vec_env("halfcheetah", 2, seed=0, processes=2)
    try:
        env.reset()
        state = get_vec_env_state(env)
        with pytest.raises(RuntimeError, match="worker failed"):  # env 1 lives in the worker
            env.set_attr("safecl_env_state", [state[0], {"format": "garbage"}])
        with pytest.raises(ValueError, match="unknown task"):  # env 0 in this process
            env.call("set_task", "no-such-task")
        obs, *_ = env.step(np.zeros((2, 6)))
        assert obs.shape == (2, 17)
    finally:
        env.close()


# --- whole runs on the fast path --------------------------------------------------------------


def _progress(path):
    df = pd.read_csv(path / "progress.csv")
    return df[[c for c in df.columns if not c.startswith("Time/")]]


@pytest.mark.slow
def test_fast_runs_are_deterministic_resume_exactly_and_match_in_process_envs(tmp_path):
    cfg = profile_config("smoke", algo="ppo-lag-ewc", compute_backend="fast", processes=2)
    train(cfg, tmp_path / "a", progress_bar=False)
    train(cfg, tmp_path / "b", progress_bar=False, stop_after_epochs=3)
    train(cfg, tmp_path / "b", progress_bar=False, resume=True)
    train(cfg.replace(processes=None), tmp_path / "c", progress_bar=False)
    a = _progress(tmp_path / "a")
    assert len(a) == cfg.total_epochs and a[C.LOSS_EWC].iloc[-1] > 0
    pd.testing.assert_frame_equal(a, _progress(tmp_path / "b"))
    pd.testing.assert_frame_equal(a, _progress(tmp_path / "c"))  # envs in 2 processes or 1


@pytest.mark.slow
def test_fast_run_killed_with_sigkill_resumes_to_the_same_log_and_leaves_no_workers(tmp_path):
    args = ["--robot", "halfcheetah", "--algo", "safe-ewc", "--seed", "1", "--profile", "smoke",
            "--set", "steps_per_task=1200", "--set", "checkpoint_every=2", "--set",
            "compute_backend=fast", "--set", "processes=2", "--no-progress"]
    cfg = profile_config("smoke", algo="safe-ewc", seed=1, steps_per_task=1200, checkpoint_every=2,
                         compute_backend="fast", processes=2)
    train(cfg, tmp_path / "full", progress_bar=False)
    killed = tmp_path / "killed"
    cmd = [sys.executable, "-m", "safecl.cli", "train", *args, "--out", str(killed)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    progress, deadline = killed / "progress.csv", time.time() + 120
    while time.time() < deadline:
        if progress.exists() and len(progress.read_text().splitlines()) >= 1 + 4:
            break
        time.sleep(0.05)
    children = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert 4 <= len(progress.read_text().splitlines()) - 1 < cfg.total_epochs
    deadline = time.time() + 30  # the workers see their pipe close and exit
    while time.time() < deadline and any(map(_running, children)):
        time.sleep(0.1)
    assert children and not any(map(_running, children))
    resumed = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    pd.testing.assert_frame_equal(_progress(tmp_path / "full"), _progress(killed))


def _stat(pid):
    """(state, parent pid) of a process from /proc, or None once it is gone."""
    try:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return fields[0], int(fields[1])


def _running(pid):
    stat = _stat(pid)
    return stat is not None and stat[0] != "Z"  # an exited orphan may wait as a zombie


def _children(pid):
    """Process ids of ``pid``'s running children (Linux /proc)."""
    stats = {int(e): _stat(e) for e in os.listdir("/proc") if e.isdigit()}
    return [p for p, stat in stats.items() if stat is not None and stat[0] != "Z" and stat[1] == pid]
