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
from matplotlib.axes import Axes

from safecl import metrics as M
from safecl.reporting.plots import STEPS_LABEL, shade_tasks


LAMBDA_AGENT = "ppo-ewc"
"""The agent of the lambda study, whose colour its figures draw in (shades of it, one per
lambda, darker for a stronger penalty; a marker each)."""


def _lambda_looks(lambdas) -> dict[float, dict]:
    """Per lambda (ascending): a shade of PPO+EWC's colour and a marker of its own."""
    from safecl.reporting.palette import LAMBDA_MARKERS, lambda_shades

    ordered = sorted(lambdas)
    shades = lambda_shades(LAMBDA_AGENT, len(ordered))
    return {lam: {"color": shade, "marker": LAMBDA_MARKERS[k % len(LAMBDA_MARKERS)]}
            for k, (lam, shade) in enumerate(zip(ordered, shades))}


def _seed_lists(lambda_runs: Mapping[float, Any]) -> dict[float, list]:
    """``{lambda: [Run, ...]}`` from a mapping to a run or to a list of runs (one per seed)."""
    out = {}
    for lam, runs in lambda_runs.items():
        runs = list(runs) if isinstance(runs, (list, tuple)) else [runs]
        out[float(lam)] = [M.as_run(r) for r in runs]
    if not out:
        raise ValueError("no lambda runs given")
    return dict(sorted(out.items()))


def _is_chosen(lam: float, chosen: float | None) -> bool:
    return chosen is not None and math.isclose(lam, chosen)


def plot_lambda_nominal(
    lambda_runs: Mapping[float, Any],
    second_task: str = "back",
    epochs_per_task: int = 50,
    ax: Axes | None = None,
    *,
    chosen: float | None = None,
    chosen_label: str = "the rule's choice",
    legend: bool = True,
) -> Axes:
    """Nominal evaluation return over training, one line per EWC lambda (lambda study).

    ``lambda_runs`` maps lambda to a run of the two-task sequence (nominal for
    ``epochs_per_task`` epochs, then ``second_task``), or to a list of such runs, one per seed:
    then the line is their mean and a light band their ± 1 std. The evaluation is read from
    ``Eval/nominal/EpRet`` or SafePO's ``Metrics/NominalEvalEpRet``. The second task's stretch is
    shaded: that is where EWC must hold the nominal return. Each lambda is a shade of PPO+EWC's
    colour with a marker of its own. Runs that stopped early are drawn as far as they go and
    marked in the legend. ``chosen`` is drawn thick and named ``chosen_label`` in the legend.
    """
    by_lambda = _seed_lists(lambda_runs)
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
    first = next(iter(by_lambda.values()))[0]
    spe = first.steps_per_epoch or 20_000
    shade_tasks(ax, ("nominal", second_task), epochs_per_task * spe)
    looks = _lambda_looks(by_lambda)
    for lam, runs in by_lambda.items():
        series = []
        for run in runs:
            y = M.eval_series(run, "nominal", second_task)
            if y is None:
                raise ValueError(f"lambda {lam:g}: run {run.name!r} has no nominal evaluation column")
            series.append(y)
        length = min(len(y) for y in series)
        Y = np.vstack([y[:length] for y in series])
        x = M.run_steps(runs[0])[:length] * 1e-6
        mean = np.nanmean(Y, axis=0)
        label = f"λ = {lam:g}" + (f" ({chosen_label})" if _is_chosen(lam, chosen) else "")
        if len(runs) > 1:
            label += f", {len(runs)} seeds"
        if length < 2 * epochs_per_task:
            label += f" (stopped at epoch {length})"
        ok = np.isfinite(mean)
        thick = _is_chosen(lam, chosen)
        look = looks[lam]
        ax.plot(x[ok], mean[ok], color="black" if thick else look["color"], lw=2.6 if thick else 1.3,
                marker=look["marker"], markevery=max(int(ok.sum()) // 8, 1), ms=5, label=label,
                zorder=4 if thick else 2)
        if len(runs) > 1:
            std = np.nanstd(Y, axis=0)
            ax.fill_between(x[ok], (mean - std)[ok], (mean + std)[ok],
                            color="black" if thick else look["color"],
                            alpha=0.18 if thick else 0.07, lw=0, zorder=1)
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
    chosen: float | None = None,
    chosen_label: str = "the rule's choice",
) -> Axes:
    """Final nominal vs final second-task evaluation return, one point per lambda.

    "Final" is the mean of the evaluations of the last ``last`` epochs (single evaluations are
    noisy). With a list of runs per lambda (one per seed), the point is their mean and its bars
    their ± 1 std. Points are labelled with lambda, ``chosen`` ringed in black and named;
    up and to the right is better on both tasks. Runs that stopped early are left out and named
    in a note.
    """
    by_lambda = _seed_lists(lambda_runs)
    rows = []
    for lam, runs in by_lambda.items():
        finals = pd.concat([M.lambda_final_returns({lam: run}, second_task, epochs_per_task, last)
                            for run in runs])
        done = finals[finals.complete]
        rows.append({"lambda": lam, "complete": len(done) > 0,
                     "nominal": done["nominal"].mean(), "second": done["second"].mean(),
                     "nominal_std": done["nominal"].std(ddof=0), "second_std": done["second"].std(ddof=0),
                     "seeds": len(done)})
    df = pd.DataFrame(rows)
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 4), layout="constrained")
    looks = _lambda_looks(by_lambda)
    for row in df[df.complete].itertuples():
        lam = row[1]  # the "lambda" column (a keyword, so itertuples renames it)
        thick = _is_chosen(lam, chosen)
        look = looks[lam]
        err = {} if row.seeds < 2 else {"xerr": row.second_std, "yerr": row.nominal_std}
        ax.errorbar(row.second, row.nominal, fmt=look["marker"], color=look["color"], ms=10 if thick else 7,
                    mec="black" if thick else look["color"], mew=2 if thick else 1, capsize=3, zorder=3,
                    elinewidth=1, **err)
        text = f"λ = {lam:g}" + (f"\n{chosen_label}" if thick else "")
        ax.annotate(text, (row.second, row.nominal), textcoords="offset points", xytext=(7, 5),
                    fontsize="small", fontweight="bold" if thick else "normal")
    dropped = df[~df.complete]["lambda"].tolist()
    if dropped:
        ax.text(0.01, 0.01, "not finished: " + ", ".join(f"λ = {x:g}" for x in dropped),
                transform=ax.transAxes, fontsize="small", color="#666666", va="bottom")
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
    from safecl.reporting.palette import agent_color

    colour = agent_color(LAMBDA_AGENT)
    for column, label, style in (("nominal", "final nominal return (remembering)", "--o"),
                                 ("back", "final back return (learning)", ":s"),
                                 ("score", "score: their mean", "-D")):
        ax.errorbar(x, scores[column], yerr=scores[f"{column}_std"], fmt=style, capsize=3,
                    color=colour if column == "score" else "0.35",
                    lw=2.2 if column == "score" else 1.2, label=label)
    if chosen is not None:
        ax.axvline(chosen, color="black", ls="--", lw=1.4, label=f"λ* = {chosen:g}, the rule's choice")
    ax.set_xscale("log")
    ax.set_xticks(x, [f"{v:g}" for v in x])
    ax.set_xlabel("EWC strength λ")
    ax.set_ylabel("Evaluation return")
    ax.legend(frameon=False, fontsize="small")
    return ax


def lambda_scores_table(scores: pd.DataFrame, chosen: float | None = None) -> pd.DataFrame:
    """The lambda study's table for the page (:func:`safecl.studies.working_ewc.lambda_scores`,
    indexed by lambda): per lambda the final nominal and back returns and the score, each
    ``mean ± std`` over seeds to three significant figures, the seeds, and the rule's choice
    marked."""
    from safecl.sigfig import NO_BREAK, sig

    def cell(row, column):
        std = row[f"{column}_std"]
        return sig(row[column]) if std != std else f"{sig(row[column])} ±{NO_BREAK}{sig(std)}"

    rows = []
    for lam, row in scores.iterrows():
        rows.append({"λ": f"{float(lam):g}",
                     "final nominal return (remembering)": cell(row, "nominal"),
                     "final back return (learning)": cell(row, "back"),
                     "score (their mean)": cell(row, "score"),
                     "seeds": int(row["seeds"]),
                     "choice": "λ*, the rule's choice" if chosen is not None and math.isclose(float(lam), chosen) else ""})
    return pd.DataFrame(rows)
