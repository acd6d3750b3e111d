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
:func:`plasticity_table` summarises runs grouped by agent over their seeds. :func:`log_std_reach`
is the bound the penalty puts on the log-std, from the two gradients alone, and
:func:`strength_for_reach` its inverse: the largest lambda that still allows a given move;
:func:`log_std_move` the move a table's rows made.
"""

from __future__ import annotations

import math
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


def log_std_reach(strength: float, anchors: int = 1) -> float:
    """The farthest the log-std of an action dimension can settle from its anchors' mean under a
    frozen EWC penalty of strength lambda with ``anchors`` tasks in memory: sqrt(2) / (4 lambda K).

    Every PPO update starts at ratio 1, where the surrogate -mean(rho A)'s gradient on the log-std
    of dimension j is -mean(A (z_j^2 - 1)), z = (a - mu) / sigma. The advantages are normalised
    (mean 0, population std 1), so by Cauchy-Schwarz its size is at most sqrt(mean (z_j^2 - 1)^2),
    which tends to sqrt(E[z^4] - 2 E[z^2] + 1) = sqrt(2). The penalty lambda sum_k F_k (theta -
    theta*_k)^2 has F_k = 2 on a log-std whatever the policy, so its gradient there is
    4 lambda K (theta - m), m the mean of the K anchors. Where 4 lambda K |theta - m| > sqrt(2) the
    sum of the two pulls the log-std back, whatever the advantages: it cannot stay further away.
    The bound is what the penalty forbids, not what PPO does: its own pull is usually far weaker.
    """
    if strength <= 0 or anchors < 1:
        raise ValueError(f"log_std_reach needs lambda > 0 and at least one anchor (got {strength}, {anchors})")
    return _balance(strength, anchors)


def strength_for_reach(move: float, anchors: int = 1) -> float:
    """The largest lambda at which a log-std may still settle ``move`` away from its ``anchors``'
    mean: the inverse of :func:`log_std_reach`, sqrt(2) / (4 K move)."""
    if move <= 0 or anchors < 1:
        raise ValueError(f"strength_for_reach needs a move > 0 and at least one anchor (got {move}, {anchors})")
    return _balance(move, anchors)


def _balance(x: float, anchors: int) -> float:
    """sqrt(2) = 4 lambda K move, solved for lambda or for the move (the other given as ``x``)."""
    return math.sqrt(2) / (4 * x * anchors)


def log_std_move(table: pd.DataFrame) -> pd.Series:
    """How far the log-std moved after the first task, per :func:`plasticity_table` row: the log
    of the ratio of the mean std at the first anchor to that at the end (positive: it shrank)."""
    return np.log(table["std_first_anchor"] / table["std_end"])
