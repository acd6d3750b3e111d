"""The evidence, in the logs, that the authors' EWC penalty has no gradient.

With live anchors (the authors' construction) the penalty is computed and logged but adds nothing
to the gradient, so after the first task PPO keeps stopping early on its KL limit while the
logged penalty ``Loss/Loss_ewc`` grows as the policy walks away from its anchors. With frozen
anchors (the penalty of the paper's equation) the penalty holds the policy near them: the logged
penalty stays small and PPO runs all its passes. These tables set the authors' runs beside ours
of both kinds; the Validation chapter computes them and glues them into the Method chapter.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from safecl import columns as C
from safecl import metrics as M


def _column(run: M.Run, column: str) -> np.ndarray:
    return run.progress[column].to_numpy(dtype=float) if column in run.progress else np.array([])


def _mean_std(values: Sequence[float], digits: int = 1) -> str:
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if not len(values):
        return "-"
    return f"{values.mean():,.{digits}f} ± {values.std(ddof=0):,.{digits}f}"


def first_task_table(groups: Mapping[str, Sequence[M.Run]], epochs: Sequence[int] = (10, 30, 50),
                     digits: int = 0) -> pd.DataFrame:
    """Per group of runs (a row): the return as SafePO logs it at ``epochs`` and the mean number
    of PPO passes (StopIter) over epochs 1-50, each mean ± population std over the runs."""
    rows = []
    for label, runs in groups.items():
        row = {"runs": label, "seeds": len(runs)}
        for epoch in epochs:
            row[f"return, epoch {epoch}"] = _mean_std(
                [_column(r, C.RETURN_SAFEPO if C.RETURN_SAFEPO in r.progress else C.RETURN)[epoch - 1]
                 for r in runs if len(r.progress) >= epoch], digits)
        row["mean StopIter, epochs 1-50"] = _mean_std([_column(r, C.STOP_ITER)[:50].mean() for r in runs])
        rows.append(row)
    return pd.DataFrame(rows)


def after_first_task_table(groups: Mapping[str, Sequence[M.Run]], epochs_per_task: int = 50,
                           at: Sequence[int] = (100, 200, 300, 400)) -> pd.DataFrame:
    """Per group of runs over the paper's whole sequence: the mean number of PPO passes
    (StopIter) after the first task (epochs ``epochs_per_task + 1`` to the end) and the logged
    penalty ``Loss/Loss_ewc`` at the epochs ``at``, each mean ± population std over the runs."""
    rows = []
    for label, runs in groups.items():
        row = {"runs": label, "seeds": len(runs),
               "mean StopIter after the first task": _mean_std(
                   [_column(r, C.STOP_ITER)[epochs_per_task:].mean() for r in runs])}
        for epoch in at:
            row[f"Loss_ewc, epoch {epoch}"] = _mean_std(
                [_column(r, C.LOSS_EWC)[epoch - 1] for r in runs if len(r.progress) >= epoch],
                2 if label.endswith("frozen anchors") else 1)
        rows.append(row)
    return pd.DataFrame(rows)


def revisit_start_table(groups: Mapping[str, M.Run], first: int = 52, last: int = 65) -> pd.DataFrame:
    """One run per group (a seed), epochs ``first`` to ``last`` (the second task's start): the
    range of PPO's passes and of the logged penalty, and the return at ``last``."""
    rows = []
    for label, run in groups.items():
        stop = _column(run, C.STOP_ITER)[first - 1:last]
        ewc = _column(run, C.LOSS_EWC)[first - 1:last]
        ret = _column(run, C.RETURN_SAFEPO if C.RETURN_SAFEPO in run.progress else C.RETURN)
        rows.append({"run": label, f"StopIter, epochs {first}-{last}": f"{stop.min():.0f} to {stop.max():.0f}",
                     f"Loss_ewc, epochs {first}-{last}": f"{ewc.min():.3g} to {ewc.max():.3g}",
                     f"return at epoch {last}": f"{ret[last - 1]:,.0f}" if len(ret) >= last else "-"})
    return pd.DataFrame(rows)
