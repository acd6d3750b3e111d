"""The paper's findings as claims: hand-computed statistics and verdicts, and every finding
holding on the authors' own logs (which the paper's conclusions were drawn from)."""

from __future__ import annotations

import numpy as np
import pytest

from safecl import metrics as M
from safecl.analysis import findings as F


def _values(**by_agent):
    """``cpo=dict(total_cost=[...], forget_pct=[...])`` -> the shape seed_values returns."""
    return {agent.replace("_", "-"): {m: np.array(v, dtype=float) for m, v in metrics.items()}
            for agent, metrics in by_agent.items()}


def test_less_holds_when_the_interval_is_below_zero_and_on_the_means_when_it_reaches_zero():
    claim = F.less("total_cost", "cpo", "ppo-ewc")
    clear = _values(cpo={"total_cost": [1, 2, 3]}, ppo_ewc={"total_cost": [10, 11, 12]})
    r = F.judge(claim, clear)
    assert r["statistic"] == pytest.approx(2 - 11) and r["verdict"] == F.HOLDS
    assert -11 <= r["ci_low"] < r["ci_high"] < 0  # resampled means stay within min - max = 1 - 12
    close = _values(cpo={"total_cost": [0, 10, 20]}, ppo_ewc={"total_cost": [1, 11, 21]})
    assert F.judge(claim, close)["verdict"] == F.ON_MEANS
    reversed_ = _values(cpo={"total_cost": [5, 6]}, ppo_ewc={"total_cost": [1, 2]})
    assert F.judge(claim, reversed_)["verdict"] == F.FAILS
    assert F.judge(claim, reversed_)["measured"] == "Total Cost: CPO 5.50 above PPO+EWC 1.50"


def test_with_two_seeds_a_clear_claim_has_no_interval_and_holds_only_on_the_means():
    claim = F.less("total_cost", "cpo", "ppo-ewc")
    two = _values(cpo={"total_cost": [1, 2]}, ppo_ewc={"total_cost": [100, 101]})
    r = F.judge(claim, two)
    assert r["verdict"] == F.ON_MEANS and np.isnan(r["ci_low"]) and np.isnan(r["ci_high"])
    assert r["measured"] == "Total Cost: CPO 1.50 below PPO+EWC 100"


def test_nearer_compares_distances_to_the_two_other_agents():
    claim = F.nearer("total_cost", "safe-ewc", "cpo", "ppo-ewc")
    vals = _values(safe_ewc={"total_cost": [300.0]}, cpo={"total_cost": [600.0]},
                   ppo_ewc={"total_cost": [9000.0]})
    # |300 - 600| - |300 - 9000| = 300 - 8700
    assert F.judge(claim, vals)["statistic"] == pytest.approx(-8400.0)
    far = _values(safe_ewc={"total_cost": [8000.0, 8010.0]}, cpo={"total_cost": [600.0, 610.0]},
                  ppo_ewc={"total_cost": [9000.0, 9010.0]})
    assert F.judge(claim, far)["verdict"] == F.FAILS


def test_an_agent_with_one_seed_gets_its_statistic_but_no_interval_or_verdict():
    # One seed resamples to itself: the interval would show the other agent's spread only.
    claim = F.less("total_cost", "cpo", "ppo-ewc")
    one = _values(cpo={"total_cost": [1.0]}, ppo_ewc={"total_cost": [10, 11, 12]})
    r = F.judge(claim, one)
    assert r["statistic"] == pytest.approx(1 - 11) and r["verdict"] == F.ONE_SEED
    assert np.isnan(r["ci_low"]) and np.isnan(r["ci_high"])
    good = _values(cpo={"total_cost": [600, 610], "forget_pct": [70, 80]},
                   ppo_ewc={"total_cost": [9000, 9100], "forget_pct": [40, 45]},
                   safe_ewc={"total_cost": [350], "forget_pct": [30]})
    v = F.verdicts(F.claims_table(good))
    assert list(v["verdict"]) == ["not judged (an agent has one seed)"] * 3


def test_a_finding_holds_only_when_every_claim_does():
    good = _values(cpo={"total_cost": [600, 610, 620], "forget_pct": [70, 80, 75]},
                   ppo_ewc={"total_cost": [9000, 9100, 9050], "forget_pct": [40, 45, 42]},
                   safe_ewc={"total_cost": [350, 360, 355], "forget_pct": [30, 35, 32]})
    verdicts = F.verdicts(F.claims_table(good))
    assert list(verdicts["verdict"]) == [F.HOLDS] * 3
    # CPO forgetting least breaks the first finding's forgetting claims and the third's.
    bad = {**good, "cpo": {**good["cpo"], "forget_pct": np.array([10.0, 12.0, 11.0])}}
    table = F.claims_table(bad, authors=good)
    v = F.verdicts(table).set_index("finding")["verdict"]
    assert v[F.FINDINGS[0].statement] == (f"{F.FAILS}: Forget %: PPO+EWC 42.3 above CPO 11.0; "
                                          "Forget %: Safe EWC 32.3 above CPO 11.0")
    assert v[F.FINDINGS[1].statement].startswith(F.FAILS)
    assert set(table["authors' verdict"]) == {F.HOLDS}
    missing = F.verdicts(F.claims_table({k: v for k, v in good.items() if k != "cpo"}))
    assert all(v == "not measured (runs missing)" for v in missing["verdict"])


@pytest.mark.parametrize("robot", ["halfcheetah", "ant"])
def test_every_finding_holds_on_the_authors_logs(published_logs, robot):
    runs = M.load_published_runs(published_logs, robot)
    values = F.seed_values({a: runs[a] for a in ("cpo", "ppo-ewc", "safe-ewc")})
    table = F.claims_table(values)
    assert set(table["verdict"]) == {F.HOLDS}, table[["claim", "ours", "verdict"]]
    # Averaged over tasks, e.g. CPO's HalfCheetah Total Cost = (787.4 + 386 + 629.7) / 3 (Table I).
    if robot == "halfcheetah":
        assert values["cpo"]["total_cost"].mean() == pytest.approx((787.4 + 386 + 629.7) / 3, abs=0.1)


def test_a_forget_percent_claim_over_a_return_near_zero_says_so_and_gives_the_return_units():
    # PPO+EWC left a task at a return of 40 in two of its three seeds (below the threshold, 250),
    # so its Forget % is large from a small drop; in return units it forgets less than CPO.
    values = _values(cpo={"forget_pct": [60, 65, 66], "forget": [900, 950, 1000],
                          F.SMALLEST_LEFT: [2000, 2500, 3000]},
                     ppo_ewc={"forget_pct": [200, 210, 196], "forget": [80, 90, 100],
                              F.SMALLEST_LEFT: [40, 40, 1200]})
    claim = F.less("forget_pct", "ppo-ewc", "cpo")
    judged = F.judge(claim, values)
    assert judged["verdict"] == F.FAILS
    assert judged["measured"] == "Forget %: PPO+EWC 202 above CPO 63.7"
    assert judged["note"] == ("Forget % divides by a return near 0 (a task left below 250 in size: "
                              "PPO+EWC in 2 of 3 seeds); in return units PPO+EWC 90.0 below CPO 950: holds")
    # Where every left return is larger, there is no note; nor for a metric that divides by nothing.
    far = {**values, "ppo-ewc": {**values["ppo-ewc"], F.SMALLEST_LEFT: np.array([300.0, 251.0, 1e4])}}
    assert F.judge(claim, far)["note"] == ""
    assert F.judge(F.less("forget", "ppo-ewc", "cpo"), values)["note"] == ""
    # The threshold is the one of the metric that leaves such revisits out.
    assert F.NEAR_ZERO_RETURN == M.definitions.DIVISIBLE_RETURN == 250


def test_a_finding_on_forget_percent_near_zero_carries_the_note_in_its_verdict():
    base = dict(total_cost=[9000, 9100, 9050], forget=[80, 90, 100])
    values = _values(cpo={"total_cost": [600, 610, 620], "forget_pct": [60, 65, 66], "forget": [900, 950, 1000],
                          F.SMALLEST_LEFT: [2000, 2500, 3000]},
                     ppo_ewc={**base, "forget_pct": [200, 210, 196], F.SMALLEST_LEFT: [40, 40, 1200]},
                     safe_ewc={"total_cost": [350, 360, 355], "forget_pct": [30, 35, 32], "forget": [50, 60, 55],
                               F.SMALLEST_LEFT: [100, 900, 800]})
    v = F.verdicts(F.claims_table(values)).set_index("finding")["verdict"]
    assert v[F.FINDINGS[0].statement].startswith(
        f"{F.FAILS}: Forget %: PPO+EWC 202 above CPO 63.7 (Forget % divides by a return near 0 "
        "(a task left below 250 in size: PPO+EWC in 2 of 3 seeds); in return units PPO+EWC 90.0 "
        "below CPO 950: holds)")
    # Safe EWC's claim holds, over a return near 0 in one seed: the verdict says so.
    assert v[F.FINDINGS[2].statement].startswith(f"{F.HOLDS} (Forget % divides by a return near 0")
    assert "Safe EWC in 1 of 3 seeds" in v[F.FINDINGS[2].statement]


def test_smallest_left_reads_the_return_each_task_was_left_at():
    from safecl.metrics.definitions import Readings

    class _Run:  # task_readings is what smallest_left asks of a run
        pass
    readings = {"nominal": Readings(visit_costs=(0.0,) * 4, left=(1500.0, -30.0, 2000.0), returned=(0.0,) * 3,
                                    cost_left=(0.0,) * 3, cost_returned=(0.0,) * 3, transfer=(),
                                    final=0.0, first_final=0.0, end_of_run=0.0, visit_returns=()),
                "back": Readings(visit_costs=(0.0,), left=(), returned=(), cost_left=(), cost_returned=(),
                                 transfer=(), final=0.0, first_final=0.0, end_of_run=0.0, visit_returns=())}
    import unittest.mock as mock
    with mock.patch.object(F.M, "task_readings", lambda run, convention: readings):
        assert F.smallest_left(_Run()) == 30.0
    with mock.patch.object(F.M, "task_readings", lambda run, convention: {"back": readings["back"]}):
        assert np.isnan(F.smallest_left(_Run()))
