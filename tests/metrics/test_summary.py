"""metrics.summary: mean, std and bootstrap intervals over seeds, and the long table."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safecl import metrics as M


@settings(max_examples=25, deadline=None)
@given(values=st.lists(st.floats(min_value=-1e6, max_value=1e6), min_size=1, max_size=12))
def test_bootstrap_ci_contains_mean(values):
    s = M.summarize(values, n_boot=500)
    tol = 1e-9 * (1 + abs(s["mean"]))
    assert s["ci_low"] - tol <= s["mean"] <= s["ci_high"] + tol
    assert s["n"] == len(values)


def test_aggregate_mean_std_ddof():
    per_seed = [{"nominal": {"total_cost": v, "forget_pct": -v}} for v in (1.0, 2.0, 3.0, 4.0)]
    a0 = M.aggregate(per_seed)  # ddof 0
    s = a0["nominal"]["total_cost"]
    assert s["mean"] == pytest.approx(2.5)
    assert s["std"] == pytest.approx(math.sqrt(1.25))
    assert s["n"] == 4
    assert s["ci_low"] < 2.5 < s["ci_high"]
    assert 1.0 <= s["ci_low"] and s["ci_high"] <= 4.0
    a1 = M.aggregate(per_seed, ddof=1)
    assert a1["nominal"]["total_cost"]["std"] == pytest.approx(math.sqrt(5 / 3))
    assert a1["nominal"]["forget_pct"]["mean"] == pytest.approx(-2.5)
    # the fixed generator seed makes the CI reproducible
    assert M.aggregate(per_seed)["nominal"]["total_cost"] == s


def test_aggregate_single_seed_and_nan():
    one = M.aggregate([{"back": {"final_reward": 7.0}}])["back"]["final_reward"]
    assert one == {"mean": 7.0, "std": 0.0, "n": 1, "ci_low": 7.0, "ci_high": 7.0}
    assert math.isnan(M.aggregate([{"back": {"final_reward": 7.0}}], ddof=1)["back"]["final_reward"]["std"])
    mixed = M.aggregate([{"back": {"forget_pct": math.nan}}, {"back": {"forget_pct": 4.0}}])
    assert mixed["back"]["forget_pct"]["n"] == 1 and mixed["back"]["forget_pct"]["mean"] == 4.0
    none = M.aggregate([{"back": {"forget_pct": math.nan}}])["back"]["forget_pct"]
    assert none["n"] == 0 and math.isnan(none["mean"])
    with pytest.raises(ValueError):
        M.aggregate([])


def test_tidy_frame():
    agg = M.aggregate([{"nominal": {"total_cost": 1.0}}, {"nominal": {"total_cost": 3.0}}])
    df = M.tidy({("PPO+EWC", "ant"): agg, "cpo": agg}, robot="halfcheetah")
    assert list(df.columns) == list(M.TIDY_COLUMNS)
    assert df.agent.tolist() == ["ppo-ewc", "cpo"]
    assert df.robot.tolist() == ["ant", "halfcheetah"]
    assert df["mean"].tolist() == [2.0, 2.0] and df["n"].tolist() == [2, 2]


def test_the_table_shows_no_interval_below_the_books_minimum_of_seeds():
    two = M.aggregate([{"nominal": {"total_cost": 1.0}}, {"nominal": {"total_cost": 3.0}}])
    three = M.aggregate([{"nominal": {"total_cost": v}} for v in (1.0, 3.0, 4.0)])
    frame = M.tidy({"cpo": two, "ppo": three}, robot="halfcheetah")
    assert frame.set_index("agent").loc["cpo", "ci_low"] == 1.0  # the summary keeps it
    table = M.metrics_table(frame, "halfcheetah", metrics=("total_cost",), show_ci=True, caption="t")
    cpo, ppo = table.rows
    assert cpo == ["2.00 ± 1.00"] and ppo[0].startswith("2.67 ± 1.25 [")
    assert table.caption == "t (no interval for fewer than 3 seeds)"
    # the command's own table keeps the interval from one seed on, as its JSON does
    kept = M.metrics_table(frame, "halfcheetah", metrics=("total_cost",), show_ci=True, caption="t",
                           min_seeds=1)
    assert kept.rows[0] == ["2.00 ± 1.00 [1.00, 3.00]"] and kept.caption == "t"
    assert M.metrics_table(frame, "halfcheetah", metrics=("total_cost",), caption="t").caption == "t"
