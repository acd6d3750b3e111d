"""Curves over training from several seeds: steps, aligned columns, smoothing, revisit returns.

The figures draw a mean over seeds with a band; what goes into that mean (which epochs, which
column, which steps on the x axis, which return at the end of a visit) is decided here, on
runs, so it can be tested and reused without drawing anything.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from safecl.columns import RETURN, TOTAL_STEPS, eval_return_column
from safecl.metrics.layout import parse_sequence, task_layout
from safecl.metrics.runs import Run, as_runs
from safecl.study import PAPER_SEQUENCE


def run_steps(run: Run) -> np.ndarray:
    """Environment steps at the end of each epoch: ``Train/TotalSteps``, else epochs x steps per epoch."""
    df = run.progress
    if TOTAL_STEPS in df.columns and df[TOTAL_STEPS].notna().all():
        return df[TOTAL_STEPS].to_numpy(dtype=float)
    spe = run.steps_per_epoch
    if not spe:
        raise ValueError(f"run {run.name!r} has no {TOTAL_STEPS!r} column and no steps_per_epoch")
    return (np.arange(len(df)) + 1.0) * spe


def stack_runs(runs: Sequence[Run], column: str) -> tuple[np.ndarray, np.ndarray]:
    """``(steps, values)``: ``column`` of each run, one row per run, cut to the shortest run.

    The steps are the first run's; the runs are aligned epoch by epoch, so the column means
    over axis 0 are the mean over seeds at each epoch.
    """
    n = min(len(r.progress) for r in runs)
    x = run_steps(runs[0])[:n]
    ys = []
    for r in runs:
        if column not in r.progress.columns:
            raise ValueError(f"run {r.name!r} has no column {column!r}")
        ys.append(r.progress[column].to_numpy(dtype=float)[:n])
    return x, np.vstack(ys)


def smoothed(Y: np.ndarray, smooth: int) -> np.ndarray:
    """Each row's centred moving average over ``smooth`` epochs (``Y`` itself for ``smooth <= 1``)."""
    if smooth <= 1:
        return Y
    return pd.DataFrame(Y.T).rolling(smooth, center=True, min_periods=1).mean().to_numpy().T


def resolve_schedule(schedule: Any, runs: Sequence[Run]) -> tuple[tuple[str, ...], float]:
    """(tasks, steps per task) from a schedule-like object, a dict, a task list, or the runs."""
    tasks, spt = None, None
    if schedule is None:
        for r in runs:
            if r.sequence and r.steps_per_task:
                return tuple(r.sequence), float(r.steps_per_task)
        tasks = next((r.sequence for r in runs if r.sequence), None)
    elif isinstance(schedule, Mapping):
        tasks, spt = schedule.get("tasks"), schedule.get("steps_per_task")
    elif isinstance(schedule, str) or (isinstance(schedule, Sequence) and all(isinstance(t, str) for t in schedule)):
        tasks = parse_sequence(schedule)
    else:
        tasks = getattr(schedule, "tasks", None)
        spt = getattr(schedule, "steps_per_task", None)
    if tasks is None:
        tasks = PAPER_SEQUENCE
    tasks = tuple(str(t) for t in tasks)
    if spt is None:
        for r in runs:
            spe = r.steps_per_epoch
            if r.steps_per_task:
                spt = r.steps_per_task
                break
            if spe:
                epochs = r.epochs_per_task or (
                    len(r.progress) // len(tasks) if len(r.progress) >= len(tasks) else None)
                if epochs:
                    spt = spe * epochs
                    break
    if spt is None:
        raise ValueError("cannot tell the steps per task: pass schedule={'tasks': ..., 'steps_per_task': ...}")
    return tasks, float(spt)


def nominal_revisit_returns(
    runs: Sequence[Any],
    task: str = "nominal",
    sequence: Sequence[str] | None = None,
    epochs_per_task: int | None = None,
    column: str | None = None,
) -> np.ndarray:
    """Return at the last epoch of each visit of ``task``: an array (seeds x visits).

    From ``column`` when given (e.g. ``Metrics/EpRetSafePO``, what the authors logged), else
    from ``Eval/<task>/EpRet`` when the log has it at that epoch, else ``Metrics/EpRet``.
    """
    out = []
    for r in as_runs(runs):
        seq = sequence if sequence is not None else (r.sequence if r.config else None)
        E = epochs_per_task if epochs_per_task is not None else (r.epochs_per_task if r.config else None)
        visits = [v for v in task_layout(r.progress, seq, E) if v.task == task]
        if not visits:
            raise ValueError(f"task {task!r} is not in run {r.name!r}'s sequence")
        ret = r.progress[column or RETURN].to_numpy(dtype=float)
        col = eval_return_column(task)
        ev = r.progress[col].to_numpy(dtype=float) if column is None and col in r.progress.columns else None
        vals = []
        for v in visits:
            x = ev[v.last] if ev is not None and np.isfinite(ev[v.last]) else ret[v.last]
            vals.append(x)
        out.append(vals)
    n = min(len(v) for v in out)
    return np.array([v[:n] for v in out], dtype=float)
