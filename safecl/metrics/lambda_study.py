"""The EWC lambda study's numbers: per lambda, the evaluation returns on both tasks.

Each run of the study trains nominal, then a second task, with one EWC weight; what matters is
how much nominal return survives the second task and how well the second task is learned.
Our logs and SafePO's name the evaluation columns differently; :func:`eval_series` reads either.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
import pandas as pd

from safecl.columns import SAFEPO_LEG_EVAL_RETURN, SAFEPO_NOMINAL_EVAL_RETURN, eval_return_column
from safecl.metrics.runs import Run, as_run


def eval_series(run: Run, which: str, second_task: str) -> np.ndarray | None:
    """The evaluation return of nominal (``which="nominal"``) or of the second task, per epoch.

    Read from ``Eval/<task>/EpRet``, else SafePO's ``Metrics/NominalEvalEpRet`` /
    ``Metrics/LegEvalEpRet``; None when the log has neither.
    """
    df = run.progress
    if which == "nominal":
        cols = [eval_return_column("nominal"), SAFEPO_NOMINAL_EVAL_RETURN]
    else:
        cols = [eval_return_column(second_task), SAFEPO_LEG_EVAL_RETURN]
    for c in cols:
        if c in df.columns:
            return df[c].to_numpy(dtype=float)
    return None


def sorted_lambda_runs(lambda_runs: Mapping[float, Any]) -> list[tuple[float, Run]]:
    """``[(lambda, Run)]`` by increasing lambda (runs given as Runs, DataFrames or paths)."""
    if not lambda_runs:
        raise ValueError("no lambda runs given")
    return sorted(((float(lam), as_run(r)) for lam, r in lambda_runs.items()), key=lambda t: t[0])


def lambda_final_returns(
    lambda_runs: Mapping[float, Any], second_task: str = "back", epochs_per_task: int = 50, last: int = 1
) -> pd.DataFrame:
    """Final nominal and second-task evaluation returns per lambda (mean of the ``last`` epochs).

    Columns: lambda, nominal, second, complete (False for runs that stopped before the end of
    the second task; their values are NaN).
    """
    rows = []
    for lam, run in sorted_lambda_runs(lambda_runs):
        nom = eval_series(run, "nominal", second_task)
        sec = eval_series(run, second_task, second_task)
        if nom is None or sec is None:
            raise ValueError(f"lambda {lam:g}: run {run.name!r} lacks evaluation columns")
        complete = len(nom) >= 2 * epochs_per_task
        end = 2 * epochs_per_task
        rows.append({
            "lambda": lam,
            "nominal": float(np.nanmean(nom[end - last:end])) if complete else math.nan,
            "second": float(np.nanmean(sec[end - last:end])) if complete else math.nan,
            "complete": complete,
        })
    return pd.DataFrame(rows)
