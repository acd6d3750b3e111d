"""The replay of an evaluation whose normaliser learns from its own episodes: the running moments
by hand, the wiring of the three phases, and a real replay of a smoke run."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safecl.acting.policy import load_policy
from safecl.analysis import private_normaliser as PN
from safecl.envs import make_env


def test_running_moments_by_hand_after_one_observation():
    m = PN.RunningMoments(2)
    m.update(np.array([2.0, -1.0]))
    c = 1e-4  # the prior's count: mean 0, variance 1
    np.testing.assert_allclose(m.mean, np.array([2.0, -1.0]) / (1 + c))
    np.testing.assert_allclose(m.var, (c + np.array([4.0, 1.0]) * c / (1 + c)) / (1 + c))
    assert m.count == pytest.approx(1 + c)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=1, max_size=40))
def test_running_moments_are_the_pooled_moments_of_the_prior_and_the_data(xs):
    m = PN.RunningMoments(1)
    for x in xs:
        m.update(np.array([x]))
    c, x = 1e-4, np.array(xs)
    mean = x.sum() / (len(x) + c)  # the prior pseudo-sample has mean 0, variance 1, weight c
    var = (c * (1.0 + mean**2) + ((x - mean) ** 2).sum()) / (len(x) + c)
    np.testing.assert_allclose(m.mean, [mean], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(m.var, [var], rtol=1e-7, atol=1e-9)


def test_an_episode_with_private_moments_feeds_them_every_observation_it_acts_on(trained_run):
    _, out = trained_run
    policy = load_policy(out, "visit1-back").seed(0)
    own_mean = policy.obs_mean.copy()
    env = make_env(policy.robot, "back", **policy.env_kwargs())
    moments = PN.RunningMoments(policy.obs_dim)
    PN.episode_return(policy, env, seed=3, moments=moments)
    length = policy.env_kwargs()["max_episode_steps"]  # HalfCheetah never terminates early
    assert moments.count == pytest.approx(length + 1e-4)  # the reset observation and every later one but the last
    assert policy.obs_mean is moments.mean and not np.allclose(own_mean, moments.mean)
    env.close()


def test_the_replay_runs_three_phases_and_its_own_phase_is_the_plain_episode(trained_run):
    _, out = trained_run  # smoke: nominal, back, nominal; the replay reads visit 0 and visit 1
    frame = PN.replay_run(out, warmup=2, episodes=3)
    assert list(frame.columns) == list(PN.COLUMNS)
    assert frame.groupby("phase").size().to_dict() == {"warm-up": 2, "private": 3, "own": 3}
    back = load_policy(out, "visit1-back")
    again = load_policy(out, "visit1-back")
    from safecl.acting.evaluate import episode_seed
    seed = int(back.info["seed"])
    again.seed(episode_seed(seed, PN.TASK, 1_000_000 + 2))
    env = make_env(back.robot, PN.TASK, **back.env_kwargs())
    expected = [PN.episode_return(again, env, episode_seed(seed, PN.TASK, 2 + k)) for k in range(3)]
    env.close()
    np.testing.assert_allclose(frame.loc[frame["phase"] == "own", "return"], expected)
    assert not np.allclose(frame.loc[frame["phase"] == "private", "return"], expected)


def test_the_summary_is_each_phases_mean_over_its_last_episodes():
    frame = pd.DataFrame({"phase": ["warm-up"] * 3 + ["private"] * 2 + ["own"] * 2,
                          "episode": [0, 1, 2, 1, 0, 0, 1],
                          "return": [100.0, 1.0, 3.0, 10.0, -10.0, 5.0, 7.0]})
    assert PN.summary(frame, last=2) == {"warm-up": 2.0, "private": 0.0, "own": 6.0}
    assert PN.summary(frame.iloc[:3], last=2)["own"] != PN.summary(frame.iloc[:3], last=2)["own"]  # NaN


def test_the_cache_lives_under_derived_and_is_read_back(tmp_path):
    run = tmp_path / "lambda" / "halfcheetah" / "ppo-ewc" / "seed0-abc"
    path = PN.derived_path(tmp_path, run)
    assert path == tmp_path / "derived" / "private-normaliser" / "lambda" / "halfcheetah" / "ppo-ewc" / "seed0-abc.csv"
    assert PN.cached_replay(tmp_path, run) is None
    path.parent.mkdir(parents=True)
    pd.DataFrame({"phase": ["own"], "episode": [0], "return": [1.5]}).to_csv(path, index=False)
    assert PN.cached_replay(tmp_path, run)["return"].tolist() == [1.5]
