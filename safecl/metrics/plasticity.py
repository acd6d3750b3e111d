"""How much an actor still moves once its first task is learned: plasticity read from the logs.

An EWC penalty with a gradient, lambda * sum_i F_i (theta_i - theta*_i)^2, pulls the actor back
towards the parameters it had when the first task visit ended (the first anchor). Where it is
strong against PPO's surrogate, whose advantages are normalised to unit scale, the actor can
hardly leave that anchor, and two logged quantities show it without any new instrumentation:

- the policy's standard deviation (``Train/PolicyStd``), which PPO shrinks as it learns, stays
  where it was at the first anchor: the log-std is an actor parameter like any other, and the
  Fisher of a Gaussian's log-std is E[(z^2 - 1)^2] = 2 per action dimension whatever the policy,
  so the penalty's gradient 2 lambda F (theta - theta*) on it is 4 lambda (theta - theta*);
- the KL divergence of each update from the acting policy (``Train/KL``) falls, and PPO stops
  hitting its KL early stop (``Train/StopIter`` reaches the most passes allowed).

:func:`plasticity` reads them for one run, before and after the end of its first task visit;
:func:`plasticity_table` summarises runs grouped by agent over their seeds.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from safecl.columns import KL, POLICY_STD, STOP_ITER
from safecl.metrics.runs import Run

PLASTICITY_COLUMNS: Mapping[str, str] = {
    "std_first_anchor": "policy std at the first anchor",
    "std_end": "policy std at the end",
    "kl_first_visit": "update KL, first visit",
    "kl_after": "update KL, after it",
    "passes_after": "PPO passes, after it",
}
"""The columns of :func:`plasticity` and :func:`plasticity_table`, with their display names."""


def plasticity(run: Run) -> dict[str, float]:
    """One run's plasticity: the policy std at the end of its first task visit (where EWC sets
    its first anchor) and at its last logged epoch, and the mean update KL and PPO passes per epoch
    within the first visit and after it (NaN where the run has not reached past its first visit).

    The first visit is the first ``epochs_per_task`` rows of the log (from the run's config).
    """
    per_task = run.epochs_per_task
    if not per_task:
        raise ValueError(f"run {run.name!r}: its config does not say how many epochs a task has")
    log = run.progress
    first, after = log.iloc[:per_task], log.iloc[per_task:]

    def mean(frame: pd.DataFrame, column: str) -> float:
        return float(frame[column].mean()) if column in frame and len(frame) else float("nan")

    reached = len(log) >= per_task
    return {
        "std_first_anchor": float(log[POLICY_STD].iloc[per_task - 1]) if reached else float("nan"),
        "std_end": float(log[POLICY_STD].iloc[-1]) if len(after) else float("nan"),
        "kl_first_visit": mean(first, KL),
        "kl_after": mean(after, KL),
        "passes_after": mean(after, STOP_ITER),
    }


def plasticity_table(runs_by_label: Mapping[str, Sequence[Run]]) -> pd.DataFrame:
    """Per label (an agent, a lambda): the mean over its runs of each :func:`plasticity` column,
    with the number of runs in ``seeds``; labels in the order given."""
    rows = []
    for label, runs in runs_by_label.items():
        values = pd.DataFrame([plasticity(run) for run in runs])
        if values.empty:
            continue
        rows.append({"agent": label, **{k: float(np.nanmean(values[k])) if values[k].notna().any()
                                        else float("nan") for k in PLASTICITY_COLUMNS},
                     "seeds": len(runs)})
    return pd.DataFrame(rows, columns=["agent", *PLASTICITY_COLUMNS, "seeds"])
