"""The follow-up chapter's computations (experiments.followup) on small made-up runs: logs compared
column by column, their scores and pairwise tests, the numbers as the page prints them."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from safecl import columns as C
from safecl import metrics as M
from safecl.analysis import followup as X
from safecl.sigfig import sig
from safecl.study import PAPER_SEQUENCE


def _run(ret, cost=None, seed=0, algo="ppo", extra=None):
    n = len(ret)
    frame = pd.DataFrame({C.RETURN: np.asarray(ret, dtype=float),
                          C.COST: np.zeros(n) if cost is None else np.asarray(cost, dtype=float),
                          C.EPOCH: np.arange(1, n + 1), C.TOTAL_STEPS: np.arange(1, n + 1) * 20_000,
                          C.TIME_TOTAL: np.random.default_rng(seed).random(n), **(extra or {})})
    return M.Run(progress=frame, config={"robot": "halfcheetah", "algo": algo, "seed": seed,
                                         "schedule": {"tasks": list(PAPER_SEQUENCE), "steps_per_task": 1_000_000},
                                         "steps_per_epoch": 20_000}, name=f"{algo}{seed}")


def test_compare_logs_finds_equal_logs_and_where_two_part():
    ret = np.arange(400.0)
    kl = np.full(400, 0.01)
    a = [_run(ret, seed=s, extra={C.KL: kl}) for s in (0, 1)]
    same = [_run(ret, seed=s, extra={C.KL: kl}) for s in (0, 1)]
    table = X.compare_logs(a, same)
    assert table["first differing epoch"].isna().all() and (table["equal columns"] == 5).all()
    assert (table["columns"] == 5).all()  # the wall time is left out
    assert "In all 2 seeds" in X.equal_in_words(table, "A", "B")
    parted = kl.copy()
    parted[50:] *= 1 + 1e-6
    b = [_run(ret, seed=s, extra={C.KL: parted, C.LOSS_EWC: np.r_[np.zeros(50), np.ones(350) * s]}) for s in (0, 1)]
    table = X.compare_logs(a, b)
    assert list(table["first differing epoch"]) == [51, 51]
    assert table["differing there"].iloc[0] == C.KL
    assert table["relative difference"].iloc[0] == pytest.approx(1e-6, rel=1e-3)
    words = X.equal_in_words(table, "A", "B")
    assert "up to epoch 50 in 2 of 2 seeds" in words and "part at epoch 51" in words and f"`{C.KL}`" in words
    assert X.equal_in_words(X.compare_logs(a, [_run(ret, seed=7)]), "A", "B") == "A and B share no seed"


def test_normalised_forgetting_and_the_seed_scores():
    # the return is 100 + k through the k-th visit of the sequence (k = 0..7): the paper rows read
    # nominal's visits 0, 2, 5, 7, back's 1, 4 and front's 3, 6
    ret = 100.0 + np.repeat(np.arange(8), 50)
    run = _run(ret, cost=np.ones(400))
    forget = np.mean([np.mean([0 - 2, 2 - 5, 5 - 7]), 1 - 4, 3 - 6])
    final = np.mean([107, 104, 106])
    assert X.normalized_forgetting(run) == pytest.approx(forget / (final - 100.0)) == pytest.approx(-25 / 51)
    scores = X.seed_scores([run, _run(ret * 2, cost=np.ones(400), seed=1)])
    assert list(scores.columns) == ["seed", *X.TESTED_METRICS] and list(scores["seed"]) == [0, 1]
    assert scores["total_cost"].iloc[0] == pytest.approx(50.0)  # 50 epochs of cost 1 per visit
    assert scores["final_reward"].iloc[0] == pytest.approx(final)


def test_pairwise_tests_and_their_summary():
    rng = np.random.default_rng(0)
    scores = {name: pd.DataFrame({"seed": range(5), "final_reward": rng.normal(mu, 1, 5),
                                  "normalized_forgetting": rng.normal(0, 1, 5), "total_cost": rng.normal(0, 1, 5)})
              for name, mu in (("A", 0.0), ("B", 10.0), ("C", 0.1))}
    table = X.pairwise(scores, "final_reward")
    assert list(table["pair"]) == ["A – B", "A – C", "B – C"] and table.attrs["threshold"] == pytest.approx(0.05 / 3)
    ab = table.iloc[0]
    assert ab["U"] == 0 and ab["p"] == pytest.approx(2 / 252) and ab["interval excludes 0"]
    assert ab["below threshold"]  # 2/252 is under 0.05/3: with three pairs a complete separation passes
    shown = X.pairwise_table(table)
    assert list(shown.columns) == ["pair", "seeds", "U", "p", "passes", "difference", "95% interval", "excludes 0"]
    summary = X.tests_summary({"final_reward": table}).set_index("")
    assert summary.loc["pairs", "final reward"] == "3"
    assert summary.loc["smallest p possible", "final reward"] == "0.00794"
    assert summary.loc["pairs passing the threshold", "final reward"] == str(int(table["below threshold"].sum()))


def test_sig_writes_three_significant_figures_out():
    assert [sig(v) for v in (20006.8, 7115, 832.3, 89.43, 0.5, -17161, 3.1e-7, math.nan, 0.0)] == \
        ["20,000", "7,120", "832", "89.4", "0.500", "-17,200", "3.10e-07", "-", "0"]


def test_metric_table_blocks_and_seeds():
    theirs = M.tidy({("ppo", "halfcheetah"): M.evaluate_runs([_run(np.arange(400.0) + s, seed=s) for s in range(3)],
                                                              convention="paper")})
    ours = M.tidy({("cpo", "halfcheetah"): M.evaluate_runs([_run(np.arange(400.0))], convention="paper")})
    table = X.metric_table(theirs, ours, "halfcheetah", "final_reward", {"ppo": "PPO", "cf-ewc": "CF-EWC"},
                           {"cpo": "CPO"}, {("follow-up's logs", "ppo"): 3, ("this study", "cpo"): 1})
    assert table.groups == ["follow-up's logs", "this study"] and table.labels == ["PPO (3)", "CPO (1)"]
    assert table.columns == ["nominal", "back", "front"] and " ± " in table.rows[0][0]
    assert "Final Reward" in table.caption
