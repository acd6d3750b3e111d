"""The frontier's per-point table by hand, and its rows read from real (smoke) frontier runs."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from safecl.analysis import frontier as FR
from safecl.studies import ewc_frontier as F
from safecl.grid.backends import run_grid
from safecl.reporting.frontier import frontier_points_table
from safecl.sigfig import sig


def _rows():
    base = {"weight_drift": 0.01, "log_std_move": -0.1, "normaliser_shift": 0.2}
    rows = [{"arm": "normaliser-anchored", "lambda": 1.0, "seed": s, "retention": r, "plasticity": p,
             **base, "then": 3000.0, "now": now, "old_normaliser": old}
            for s, r, p, now, old in ((0, 1000, 3000, 1000, 1500), (1, 1200, 3100, 1200, 2200),
                                      (2, 1400, 3200, 1400, 1400))]
    rows += [{"arm": "today", "lambda": 0.0, "seed": s, "retention": r, "plasticity": 4000.0, **base,
              "then": math.nan, "now": math.nan, "old_normaliser": math.nan}
             for s, r in ((0, 500.0), (1, 700.0))]
    return pd.DataFrame(rows)


def test_the_point_table_by_hand():
    table = FR.point_table(_rows())
    assert list(zip(table["arm"], table["lambda"])) == [("today", 0.0), ("normaliser-anchored", 1.0)]
    today, anchored = table.iloc[0], table.iloc[1]
    assert today["seeds"] == 2 and today["retention"] == 600 and math.isnan(today["retention_low"])
    assert math.isnan(today["normaliser_share"])  # no decomposition there
    assert anchored["retention"] == pytest.approx(1200) and anchored["retention_low"] >= 1000
    assert anchored["retention_high"] <= 1400
    # forgetting 2000 + 1800 + 1600, the old normaliser recovers 500 + 1000 + 0
    assert anchored["normaliser_share"] == pytest.approx(1500 / 5400)
    shown = frontier_points_table(table[table["arm"] == "normaliser-anchored"]).data
    assert list(shown.columns)[:4] == ["lambda", "seeds", "retention", "plasticity"]
    assert shown.iloc[0]["retention"].startswith("1,200")


def test_the_reference_table_by_hand(monkeypatch):
    finals = {0: (1000.0, 500.0), 1: (1400.0, 700.0), 2: None}  # seed 2 not finished
    monkeypatch.setattr(F, "reference_row", lambda spec, results: None if finals[spec.config.seed] is None else
                        {"agent": spec.config.algo, "seed": spec.config.seed,
                         "retention": finals[spec.config.seed][0], "plasticity": finals[spec.config.seed][1]})
    table = FR.reference_table(F.reference_runs("paper"), "unused")
    assert table[["agent", "seeds", "retention", "plasticity"]].values.tolist() == [["cpo", 2, 1200.0, 600.0]]
    assert math.isnan(table["retention_low"].iloc[0])  # two seeds: no interval
    assert FR.reference_table([], "unused").empty


def test_sig_is_three_figures_without_exponents():
    assert [sig(x) for x in (2843.6, 0.012345, -0.5, 0.0, float("nan"), 123456.0)] == [
        "2,840", "0.0123", "-0.500", "0", "-", "123,000"]


@pytest.mark.slow
def test_rows_of_real_smoke_frontier_runs(tmp_path):
    specs = [s for s in F.frontier_runs("smoke") if s.config.ewc_lambda in (0.0, 100.0)
             and s.config.ewc_params == "all"]
    outcomes = run_grid(specs, tmp_path, max_parallel=1, report=lambda *_: None)
    assert all(o.state == "finished" for o in outcomes)
    rows = FR.run_rows(specs, tmp_path)
    assert len(rows) == len(specs)
    assert set(zip(rows["arm"], rows["lambda"])) == {("today", 0.0), ("today", 100.0),
                                                     ("normaliser-anchored", 0.0), ("normaliser-anchored", 100.0)}
    anchored = rows[rows["arm"] == "normaliser-anchored"]
    assert (anchored["normaliser_shift"] == 0).all()  # frozen after the first visit
    assert (rows[rows["arm"] == "today"]["normaliser_shift"] > 0).all()
    assert FR.choice(rows)["choice"] in set(zip(rows["arm"], rows["lambda"]))


def _point(arm, lam, retention, plasticity, drift=0.05, std=-0.5):
    row = {"arm": arm, "lambda": lam, "seeds": 3, "retention": retention, "plasticity": plasticity,
           "weight_drift": drift, "log_std_move": std}
    for q in ("retention", "plasticity"):
        row[f"{q}_low"], row[f"{q}_high"] = row[q] - 100, row[q] + 100
    return row


LABELS = {arm.name: arm.name for arm in F.ARMS}


def test_the_findings_by_hand():
    table = pd.DataFrame([
        _point("today", 0.0, 900, 2000), _point("today", 0.1, 1000, 1850), _point("today", 1.0, 1500, 500, 0.001, 0.0),
        _point("normaliser-anchored", 0.0, 1800, 1400), _point("normaliser-anchored", 1.0, 2400, -100, 0.0, 0.0),
        _point("normaliser-anchored-std-free", 1.0, 2300, 200, 0.0, -0.6),
    ])
    reach, anchoring, std_free, ends = FR.findings(table, 1800.0, LABELS)
    # the bar keeps today's EWC up to 0.1 (1850 >= 1800), neither anchored arm at any point
    assert "today up to lambda = 0.1" in reach and "normaliser-anchored at none" in reach
    assert "from 900 [800, 1000] to 1800 [1700, 1900]" in anchoring and "(70% of PPO's, below the bar)" in anchoring
    # one shared lambda (1): the free log-std moves -0.60 against 0.00, plasticity +300, bar not reached
    assert "moves -0.60 to -0.60" in std_free and "+300 to +300" in std_free and "at none of those 1" in std_free
    assert "today at lambda = 1: plasticity 500" in ends and "normaliser-anchored-std-free at lambda = 1" in ends


def test_the_findings_place_a_reference_agent_among_the_points_by_hand():
    table = pd.DataFrame([
        _point("today", 0.0, 900, 2000), _point("today", 0.1, 1000, 1850), _point("today", 1.0, 300, 500),
    ])
    references = pd.DataFrame([{"agent": "cpo", "seeds": 3, "retention": 400.0, "retention_low": 10.0,
                                "retention_high": 800.0, "plasticity": 1700.0, "plasticity_low": 1600.0,
                                "plasticity_high": 1800.0}])
    *_, cpo = FR.findings(table, 1800.0, {**LABELS, "cpo": "CPO"}, references)
    # 900/2000 and 1000/1850 beat (400, 1700) on both axes; 300/500 is below it on both
    assert cpo.startswith("CPO on the same two tasks (3 seeds) retains 400 [10, 800] and learns back to 1700 [1600, 1800]")
    assert "(below the bar)" in cpo and "2 of the 3 points are above it on both axes, 1 below it on both" in cpo
    assert len(FR.findings(table, 1800.0, LABELS)) == len(FR.findings(table, 1800.0, LABELS, references)) - 1


def test_the_findings_wait_for_the_control_and_leave_out_missing_arms():
    assert FR.findings(pd.DataFrame([_point("normaliser-anchored", 1.0, 1, 1)]), 0.0, LABELS) == []
    only_today = FR.findings(pd.DataFrame([_point("today", 0.0, 900, 2000)]), 1800.0, LABELS)
    assert len(only_today) == 1 and "today only at lambda 0 (no penalty)" in only_today[0]


def test_published_points_read_their_columns_by_hand():
    from safecl import columns as C
    from safecl.metrics import Run

    epochs = 10  # 5 a task
    log = pd.DataFrame({
        "Task/Name": ["nominal"] * 5 + ["back"] * 5,
        C.RETURN: [float(x) for x in range(10)],
        C.SAFEPO_NOMINAL_EVAL_RETURN: [100.0] * 10,
        C.SAFEPO_LEG_EVAL_RETURN: [50.0, 60.0, -9.0, -8.0, -7.0, -6.0, -5.0, -4.0, -3.0, -2.0],
    })
    run = Run(progress=log, config={"schedule": {"tasks": ["nominal", "back"], "steps_per_task": 500},
                                    "steps_per_epoch": 100}, name="lam1")
    (row,) = FR.published_points({1.0: run}).to_dict("records")
    # the rule's finals: the last FINAL_EPOCHS (5) epochs of back
    assert row["retention"] == 100.0 and row["plasticity"] == pytest.approx(-4.0)
    assert row["back_training"] == pytest.approx(7.0)  # mean of 5..9
    assert row["plasticity_best"] == -2.0  # back's epochs only: the 60 of nominal's is not back's
    assert epochs == len(log)
    short = Run(progress=log.iloc[:7], config=run.config, name="lam25")  # stops inside back
    assert FR.published_points({25.0: short}).empty
