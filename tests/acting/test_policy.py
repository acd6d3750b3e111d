"""Policy snapshots of a run: written per task visit, small, and acting as training evaluated."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

import safecl.acting
from safecl.envs import make_env
from safecl.acting.evaluate import run_episode
from safecl.acting.policy import PolicyNotFoundError, list_policies, load_policy
from safecl.config import profile_config
from safecl.training.train import train
from safecl.training.train_eval import evaluation_seed


def test_one_snapshot_per_visit_and_last(trained_run):
    _, out = trained_run
    assert list_policies(out) == ["visit0-nominal", "visit1-back", "visit2-nominal", "last"]
    for path in (out / "policies").glob("*.pt"):
        assert path.stat().st_size < 100_000
        state = torch.load(path, weights_only=True)
        assert set(state["info"]) >= {"robot", "task", "epoch", "total_steps", "fault_model"}
    back = load_policy(out, "visit1-back")
    assert back.info["task"] == "back" and back.info["epoch"] == 4
    assert back.info["total_steps"] == 4 * 400
    # the last snapshot of a finished run is the policy after the final visit
    last, final = load_policy(out), load_policy(out, "visit2-nominal")
    for a, b in zip(last.weights, final.weights):
        np.testing.assert_array_equal(a, b)


def test_policy_reproduces_the_training_evaluation(trained_run):
    """The snapshot at the end of visit 1, run with the training's evaluation seeds, returns
    what progress.csv logged for that evaluation (to float rounding)."""
    cfg, out = trained_run
    df = pd.read_csv(out / "progress.csv")
    policy = safecl.acting.load_policy(out, "visit1")  # a visit number alone is enough
    assert policy.name == "visit1-back"
    epoch = 3
    for task_index, task in enumerate(dict.fromkeys(cfg.tasks)):
        env = make_env(cfg.robot, task, max_episode_steps=cfg.max_episode_steps)
        ret, cost, length = run_episode(policy, env, evaluation_seed(cfg.seed, epoch, task_index, 0))
        env.close()
        assert ret == pytest.approx(df.loc[epoch, f"Eval/{task}/EpRet"], rel=1e-5, abs=1e-5)
        assert cost == df.loc[epoch, f"Eval/{task}/EpCost"]
        assert length == df.loc[epoch, f"Eval/{task}/EpLen"]


def test_acts_on_raw_observations_deterministic_or_sampled(trained_run):
    _, out = trained_run
    policy = load_policy(out)
    env = make_env("halfcheetah")
    obs, _ = env.reset(seed=0)
    env.close()
    a = policy(obs)
    assert a.shape == (6,) and np.array_equal(a, policy(obs))
    assert policy(np.stack([obs, obs])).shape == (2, 6)
    noisy = load_policy(out, deterministic=False, seed=3)
    b1, b2 = noisy(obs), noisy(obs)
    assert not np.allclose(b1, a) and not np.allclose(b1, b2)
    np.testing.assert_array_equal(load_policy(out, deterministic=False, seed=3)(obs), b1)
    with pytest.raises(ValueError, match="expects 17"):
        policy(np.zeros(5))


def test_missing_snapshots_say_what_to_do(tmp_path, trained_run):
    _, out = trained_run
    (tmp_path / "old").mkdir()  # a run trained before snapshots were kept: its config, no policies/
    (tmp_path / "old" / "config.json").write_text((out / "config.json").read_text())
    with pytest.raises(PolicyNotFoundError, match="no policy snapshots.*retrain"):
        load_policy(tmp_path / "old")
    with pytest.raises(PolicyNotFoundError, match="has no policy 'visit7-front'.*visit0-nominal"):
        load_policy(out, "visit7-front")
    with pytest.raises(PolicyNotFoundError, match="does not exist"):
        load_policy(tmp_path / "nowhere")


def test_an_ant_v5_policy_is_evaluated_in_the_ant_it_was_trained_in(tmp_path):
    from safecl.acting.evaluate import evaluate_policy

    cfg = profile_config("smoke", robot="ant", algo="ppo", ant_version="v5", tasks=("nominal",))
    train(cfg, tmp_path / "ant", progress_bar=False)
    policy = load_policy(tmp_path / "ant")
    assert policy.obs_dim == 105 and policy.env_kwargs()["version"] == "v5"
    result = evaluate_policy(policy, tasks=["nominal"], episodes=1, progress_bar=False)
    assert len(result.episodes["nominal"]["return"]) == 1


def test_eval_of_a_folder_that_is_not_a_run_says_so(tmp_path):
    from safecl.acting.policy import PolicyNotFoundError, load_policy

    with pytest.raises(PolicyNotFoundError, match="is not a run folder"):
        load_policy(tmp_path)
