"""The working-EWC chapter's conclusions: cell-by-cell differences and the whole-table test,
and the sentences of its summary, against values worked out by hand."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from safecl import columns as C
from safecl import metrics as M
from safecl.studies import working_ewc as W
from safecl.analysis import working_ewc_verdicts as V


def test_differences_in_words_name_only_the_cells_told_apart():
    cells = pd.DataFrame([
        {"metric": "Total Cost", "task": "nominal", "difference": -150.4, "same": False},
        {"metric": "Total Cost", "task": "back", "difference": 12.0, "same": True},
        {"metric": "Forget %", "task": "nominal", "difference": -17.1, "same": False},
        {"metric": "Forget %", "task": "front", "difference": 435.7, "same": False},
        {"metric": "Final Reward", "task": "back", "difference": 3.0, "same": True},
    ])
    assert V.differences_in_words(cells) == (
        "Total Cost lower on nominal (-150); Forget % higher on front (+436) and lower on nominal (-17); "
        "Final Reward not told apart on any task")


def test_control_in_words_counts_the_cells_and_names_those_told_apart():
    cells = pd.DataFrame([
        {"metric": "Total Cost", "task": "nominal", "difference": 812.0, "same": False, "seeds": "5/2"},
        {"metric": "Total Cost", "task": "back", "difference": -3.0, "same": True, "seeds": "5/2"},
        {"metric": "Final Reward", "task": "back", "difference": 40.0, "same": True, "seeds": "5/2"},
    ])
    assert V.control_in_words(cells) == (
        "5 seeds of the authors' PPO+EWC, 2 of PPO; 2 of 3 cells cannot be told apart; the authors' "
        "PPO+EWC minus PPO where the 95% interval excludes 0: Total Cost higher on nominal (+812); "
        "Final Reward not told apart on any task")


def _table_run(total_cost: float, final_reward: float, seed: int) -> M.Run:
    """A run whose per-task metrics are fixed (the metrics are stubbed below)."""
    return M.Run(progress=pd.DataFrame(), config={"seed": seed, "tc": total_cost, "fr": final_reward},
                 name=f"seed {seed}")


def test_cell_differences_test_the_table_as_one_by_permutation(monkeypatch):
    def metrics(run, convention="paper"):
        return {t: {"total_cost": run.config["tc"] + i, "final_reward": run.config["fr"]}
                for i, t in enumerate(("nominal", "back", "front"))}
    monkeypatch.setattr(M, "task_metrics", metrics)
    a = [_table_run(100.0 + s, 10.0 + s, s) for s in range(5)]
    same = V.cell_differences(a, [_table_run(101.0 + s, 14.0 - s, s) for s in range(5)],
                              metrics=("total_cost", "final_reward"))
    assert len(same) == 6 and same.attrs["permutation"].exact and same.attrs["permutation"].splits == 252
    assert same.attrs["permutation"].p_value > 0.2  # a shift of 1 on a spread of 1.6
    words = V.family_in_words(same.attrs["permutation"], same)
    assert "over its 6 cells, against all 252 splits" in words and "consistent with one agent" in words
    apart = V.cell_differences(a, [_table_run(900.0 + s, 12.0 - s, s) for s in range(5)],
                               metrics=("total_cost", "final_reward"))
    # Total Cost is separated on every task: the two extreme splits of 252
    assert list(apart["p (max-T)"][:3]) == pytest.approx([2 / 252] * 3)
    assert apart.attrs["permutation"].p_value == pytest.approx(2 / 252)
    assert V.family_in_words(apart.attrs["permutation"], apart).endswith(
        "gives p = 0.01: they differ, on 3 cells after the adjustment")
    assert V.control_in_words(apart).endswith(V.family_in_words(apart.attrs["permutation"], apart))


def test_mean_difference_and_its_interval_by_hand():
    rng = np.random.default_rng(0)
    # every resample of a constant side is that constant: the interval is the point 1
    assert V.mean_difference(np.array([1.0, 1.0, 1.0]), np.zeros(3), rng) == (1.0, 1.0, 1.0, False)
    # {0, 2} resampled: means 0, 1, 2 -> an interval from -1 to 1 around the difference 0
    difference, low, high, same = V.mean_difference(np.array([0.0, 2.0]), np.array([1.0, 1.0]), rng)
    assert (difference, low, high, same) == (0.0, -1.0, 1.0, True)
    # one seed on a side: no interval, and nothing told apart
    difference, low, high, same = V.mean_difference(np.array([5.0]), np.array([1.0, 2.0]), rng)
    assert difference == 3.5 and np.isnan(low) and np.isnan(high) and same
    assert V.seed_counts(pd.DataFrame({"seeds": ["5/4"]})) == "5 seeds with the working EWC, 4 with the authors'"
    assert V.seed_counts(pd.DataFrame({"seeds": ["1/5"]})) == "1 seed with the working EWC, 5 with the authors'"


def test_plasticity_in_words_puts_the_working_ewc_beside_the_authors():
    table = pd.DataFrame([
        {"agent": f"PPO+EWC, {W.AUTHORS_EWC}", "std_first_anchor": 0.47, "std_end": 0.12,
         "kl_first_visit": 0.02, "kl_after": 0.0238, "passes_after": 9.25, "seeds": 5},
        {"agent": f"PPO+EWC, {W.WORKING_EWC}", "std_first_anchor": 0.474, "std_end": 0.473,
         "kl_first_visit": 0.02, "kl_after": 0.0077, "passes_after": 38.77, "seeds": 5},
    ])
    assert V.plasticity_in_words(table, "PPO+EWC", 40) == (
        "with the working EWC, PPO+EWC's policy std is 0.47 when the first anchor is set and 0.47 at "
        "the end (with the authors' EWC 0.47 and 0.12); after its first task an update moves the "
        "policy by a mean KL of 0.0077 (authors' 0.0238), and PPO makes 38.8 of its at most 40 passes "
        "an epoch (authors' 9.2): the KL early stop seldom ends them")
    assert V.plasticity_in_words(table.iloc[:1], "PPO+EWC", 40) is None
    assert V.plasticity_in_words(table, "Safe EWC", 40) is None


def test_reach_in_words_says_which_lambdas_allow_the_authors_move_of_the_log_std():
    table = pd.DataFrame([{"agent": f"PPO+EWC, {W.AUTHORS_EWC}", "std_first_anchor": 0.47, "std_end": 0.12}])
    # move ln(0.47 / 0.12) = 1.365; sqrt(2) / (4 * 1.365) = 0.259; reach at 5: 0.0707, 0.0236 with 3
    assert V.reach_in_words(table, "PPO+EWC", (0.5, 1.0, 5.0), 5.0, 3) == (
        "the authors' PPO+EWC moves its log-std by 1.37 after its first task (the log of its mean "
        "std's ratio); a working penalty forbids that move at any lambda above 0.26 (no lambda of the "
        "grid allows it): at lambda* = 5 the log-std cannot settle further than 0.071 from one anchor, "
        "0.024 once each of the 3 tasks has one")
    assert "(of the grid, only lambda = 0.01, 0.1 allow it)" in V.reach_in_words(table, "PPO+EWC", (0.01, 0.1, 1.0), 0.1, 3)
    assert V.reach_in_words(table, "Safe EWC", (0.5,), 5.0, 3) is None
    wider = table.assign(std_end=0.5)  # a std that grew: no move for the bound to forbid
    assert V.reach_in_words(wider, "PPO+EWC", (0.5,), 5.0, 3) is None


def test_first_epochs_agree_counts_the_shared_seeds_whose_first_return_is_the_same():
    def run(seed, first, *rest):
        df = pd.DataFrame({C.RETURN: [first, *rest]})
        return M.Run(progress=df, config={"seed": seed})

    a = [run(0, -638.79, 5.0), run(1, -600.0, 7.0), run(2, float("nan")), run(3, 1.0)]
    b = [run(0, -647.35, 5.0), run(1, -600.0, 9.0), run(2, float("nan")), run(4, 1.0)]
    # seed 0 parts in its first epoch, seed 1 later; seed 2 logged no episode, 3 and 4 are unpaired
    assert V.first_epochs_agree(a, b) == (1, 2)
    assert V.first_epochs_agree(a, []) == (0, 0)
