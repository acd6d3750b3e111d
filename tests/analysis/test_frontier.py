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
