"""evaluate_policy: per-task summaries with confidence intervals, reproducible, optional video."""

from __future__ import annotations

import json

import imageio.v3 as iio
import numpy as np
import pytest

from safecl.acting.evaluate import episode_seed, evaluate_policy
from safecl.acting.policy import load_policy


def test_summaries_are_reproducible_and_carry_intervals(trained_run):
    _, out = trained_run
    policy = load_policy(out, "visit1-back")
    a = evaluate_policy(policy, ["nominal", "back"], episodes=3, seed=5, progress_bar=False)
    b = evaluate_policy(policy, ["back"], episodes=3, seed=5, progress_bar=False)
    # a task's episodes do not depend on the other tasks evaluated
    assert a.episodes["back"] == b.episodes["back"]
    s = a.summary()["nominal"]["return"]
    values = a.episodes["nominal"]["return"]
    assert s["n"] == 3 and s["mean"] == pytest.approx(np.mean(values))
    assert s["std"] == pytest.approx(np.std(values))
    assert min(values) <= s["ci_low"] <= s["mean"] <= s["ci_high"] <= max(values)
    assert a.episodes["nominal"]["length"] == [100.0] * 3
    doc = json.loads(json.dumps(a.to_json()))
    assert doc["tasks"]["back"]["cost"].keys() >= {"mean", "std", "n", "ci_low", "ci_high"}
    assert doc["policy"]["name"] == "visit1-back" and doc["deterministic"] is True
    assert "return mean ± std [95% CI]" in a.table()
    assert len({episode_seed(5, "back", k) for k in range(3)}) == 3


def test_stochastic_evaluation_differs_and_repeats(trained_run):
    _, out = trained_run
    policy = load_policy(out)
    kwargs = dict(tasks=["nominal"], episodes=2, seed=1, progress_bar=False)
    mean = evaluate_policy(policy, **kwargs).episodes["nominal"]["return"]
    s1 = evaluate_policy(policy, deterministic=False, **kwargs).episodes["nominal"]["return"]
    s2 = evaluate_policy(policy, deterministic=False, **kwargs).episodes["nominal"]["return"]
    assert s1 == s2 and s1 != mean


def test_video_holds_one_captioned_episode_per_task(trained_run, tmp_path):
    _, out = trained_run
    policy = load_policy(out)
    path = tmp_path / "watch.gif"
    result = evaluate_policy(policy, ["nominal", "back"], episodes=2, seed=0, max_episode_steps=30,
                             video=path, video_size=(160, 120), progress_bar=False)
    frames = iio.imread(path, index=None)
    # the reset frame and one frame per step, for the first episode of each task
    assert frames.shape[0] == sum(int(result.episodes[t]["length"][0]) + 1 for t in ("nominal", "back"))
    assert frames.shape[1:3] == (120, 160)
    # the caption band (dark, with white text) sits at the top left
    assert frames[5, :20, :60].mean() < frames[5, 60:, :].mean()


def test_bad_arguments_fail_before_any_episode(trained_run):
    _, out = trained_run
    policy = load_policy(out)
    with pytest.raises(ValueError, match="unknown task|task"):
        evaluate_policy(policy, ["sideways"], progress_bar=False)
    with pytest.raises(ValueError, match="positive integer"):
        evaluate_policy(policy, episodes=0, progress_bar=False)
    with pytest.raises(ValueError, match=r"\.mp4 or \.gif"):
        evaluate_policy(policy, video="x.avi", progress_bar=False)
