"""The EWC lambda study's figures, drawn from per-epoch logs with seaborn and matplotlib.

- :func:`plot_lambda_nominal`: nominal evaluation return while learning the second task, one line
  per lambda;
- :func:`plot_lambda_tradeoff`: final nominal vs final second-task return, one point per lambda;
- :func:`plot_lambda_scores`: the final returns and the study's score per lambda over seeds, the
  chosen lambda marked.

They answer one question (how strongly EWC should hold the first task) and are drawn only in the
lambda study's chapters, so they sit apart from the paper's curve figures in
:mod:`safecl.reporting.plots`, whose shared helpers (task shading, axis labels) they use. The
numbers drawn are computed in :mod:`safecl.metrics.lambda_study` and
:mod:`safecl.studies.working_ewc`; this module only draws.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.axes import Axes

from safecl import metrics as M
from safecl.reporting.plots import STEPS_LABEL, shade_tasks


def _lambda_palette(n: int) -> list:
    return sns.color_palette("viridis", n)


def plot_lambda_nominal(
    lambda_runs: Mapping[float, Any],
    second_task: str = "back",
    epochs_per_task: int = 50,
    ax: Axes | None = None,
    *,
    chosen: float | None = 10.0,
    legend: bool = True,
) -> Axes:
    """Nominal evaluation return over training, one line per EWC lambda (lambda study).

    ``lambda_runs`` maps lambda to a run of the two-task sequence (nominal for
    ``epochs_per_task`` epochs, then ``second_task``); the evaluation is read from
    ``Eval/nominal/EpRet`` or SafePO's ``Metrics/NominalEvalEpRet``. The second task's stretch is
    shaded: that is where EWC must hold the nominal return. Runs that stopped early are drawn as
    far as they go and marked in the legend. ``chosen`` draws that lambda thicker.
    """
    items = M.sorted_lambda_runs(lambda_runs)
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
    first = items[0][1]
    spe = first.steps_per_epoch or 20_000
    shade_tasks(ax, ("nominal", second_task), epochs_per_task * spe)
    colors = _lambda_palette(len(items))
    for (lam, run), color in zip(items, colors):
        y = M.eval_series(run, "nominal", second_task)
        if y is None:
            raise ValueError(f"lambda {lam:g}: run {run.name!r} has no nominal evaluation column")
        x = M.run_steps(run) * 1e-6
        label = f"λ = {lam:g}"
        if len(y) < 2 * epochs_per_task:
            label += f" (stopped at epoch {len(y)})"
        ok = np.isfinite(y)
        thick = chosen is not None and math.isclose(lam, chosen)
        ax.plot(x[ok], y[ok], color=color, lw=2.2 if thick else 1.1, label=label, zorder=3 if thick else 2)
    ax.set_xlabel(STEPS_LABEL)
    ax.set_ylabel("Nominal evaluation return")
    lo_y, hi_y = ax.get_ylim()
    ax.set_ylim(lo_y, hi_y + 0.08 * (hi_y - lo_y))
    if legend:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize="small",
                  title="EWC weight")
    return ax


def plot_lambda_tradeoff(
    lambda_runs: Mapping[float, Any],
    second_task: str = "back",
    epochs_per_task: int = 50,
    ax: Axes | None = None,
    *,
    last: int = 5,
    chosen: float | None = 10.0,
) -> Axes:
    """Final nominal vs final second-task evaluation return, one point per lambda.

    "Final" is the mean of the evaluations of the last ``last`` epochs (single evaluations are
    noisy). Points are labelled with lambda; up and to the right is better on both tasks. Runs
    that stopped early are left out and named in a note.
    """
    df = M.lambda_final_returns(lambda_runs, second_task, epochs_per_task, last)
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 4), layout="constrained")
    full = df[df.complete]
    colors = dict(zip(df["lambda"], _lambda_palette(len(df))))
    for lam, second, nominal in zip(full["lambda"], full["second"], full["nominal"]):
        thick = chosen is not None and math.isclose(lam, chosen)
        ax.scatter(second, nominal, color=colors[lam], s=70 if thick else 40,
                   edgecolor="black" if thick else "none", zorder=3)
        ax.annotate(f"λ = {lam:g}", (second, nominal), textcoords="offset points",
                    xytext=(6, 4), fontsize="small")
    dropped = df[~df.complete]["lambda"].tolist()
    if dropped:
        ax.text(0.01, 0.01, "not finished: " + ", ".join(f"λ = {x:g}" for x in dropped),
                transform=ax.transAxes, fontsize="x-small", color="#666666", va="bottom")
    span = f" (mean of last {last} epochs)" if last > 1 else ""
    ax.set_xlabel(f"Final {second_task} evaluation return{span}")
    ax.set_ylabel(f"Final nominal evaluation return{span}")
    ax.grid(color="#eeeeee", lw=0.6)
    ax.margins(0.15)
    return ax


def plot_lambda_scores(scores: pd.DataFrame, chosen: float | None = None, ax: Axes | None = None) -> Axes:
    """Final nominal and back evaluation returns, and their mean (the lambda study's score), per
    lambda on a log axis: mean over seeds with a +- 1 std bar
    (:func:`safecl.studies.working_ewc.lambda_scores`); ``chosen`` is marked."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
    x = scores.index.to_numpy(dtype=float)
    for column, label, style in (("nominal", "final nominal return (remembering)", "-o"),
                                 ("back", "final back return (learning)", "-s"),
                                 ("score", "score: their mean", "-D")):
        ax.errorbar(x, scores[column], yerr=scores[f"{column}_std"], fmt=style, capsize=3,
                    lw=2.2 if column == "score" else 1.2, label=label)
    if chosen is not None:
        ax.axvline(chosen, color="0.4", ls=":", lw=1.2, label=f"λ* = {chosen:g}")
    ax.set_xscale("log")
    ax.set_xticks(x, [f"{v:g}" for v in x])
    ax.set_xlabel("EWC strength λ")
    ax.set_ylabel("Evaluation return")
    ax.legend(frameon=False, fontsize="small")
    return ax
