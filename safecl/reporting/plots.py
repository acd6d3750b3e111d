"""The paper's curve figures, drawn from per-epoch logs with seaborn and matplotlib, and the
helpers every figure of the book shares.

- :func:`plot_training_curves`: return or cost over environment steps, the task stretches shaded
  and labelled, mean ± std over seeds per agent (paper Figs. 2a/2b and 4a/4b);
- :func:`plot_nominal_revisits`: return at the end of each nominal visit against the number of
  times nominal was visited before (Fig. 3);
- :func:`plot_runs`: ``safecl plot``: the curves of run folders, grouped by agent variant, into a file;
- :func:`save_figure`: PNG and PDF side by side;
- the shared helpers: :func:`agent_color`, :func:`task_color`, :func:`shade_tasks` and the axis
  labels (:data:`RETURN_LABEL`, :data:`COST_LABEL`, :data:`LENGTH_LABEL`, :data:`STEPS_LABEL`).

The book's other figures live beside this module and draw with its helpers:
:mod:`safecl.reporting.lambda_plots` (the EWC lambda study) and
:mod:`safecl.reporting.diagnostic_plots` (the validation against the authors' runs and the
epoch-time breakdown).

Every agent has one colour across the book (:data:`~safecl.reporting.palette.AGENT_COLORS`; variants of an agent, such as
the authors' and the working EWC, share it and differ in line style: :mod:`safecl.reporting.palette`)
and every task one light shade (:data:`TASK_COLORS`). The numbers drawn (curves stacked over seeds, returns at the end of each
visit, the runs under a folder) are computed in :mod:`safecl.metrics`
(:mod:`~safecl.metrics.curves`), so this module only draws and a figure's numbers can be checked
without drawing it. Nothing here picks a matplotlib backend; headless, matplotlib falls back to
Agg by itself (set ``MPLBACKEND=Agg`` to be explicit).
"""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from safecl import columns as C
from safecl import metrics as M
from safecl.reporting.palette import agent_color, point_style

#: Light background shades of the task stretches.
TASK_COLORS: Mapping[str, str] = MappingProxyType(
    {"nominal": "#eeeeee", "back": "#fde6c4", "front": "#dcebf7"}
)
_EXTRA_TASK_SHADES = ("#e3f1dc", "#f3e0ef", "#f7f3d0")

RETURN_LABEL = "Episode return"
COST_LABEL = "Episode cost (steps above speed limit)"
LENGTH_LABEL = "Episode length (steps)"
STEPS_LABEL = "Environment steps (millions)"


def task_color(task: str) -> str:
    if task in TASK_COLORS:
        return TASK_COLORS[task]
    return _EXTRA_TASK_SHADES[sum(map(ord, task)) % len(_EXTRA_TASK_SHADES)]


def shade_tasks(
    ax: Axes, tasks: Sequence[str], steps_per_task: float, scale: float = 1e-6, labels: bool = True
) -> None:
    """Shade each task stretch of the schedule and write its name at the top of the axes."""
    trans = ax.get_xaxis_transform()
    for k, task in enumerate(tasks):
        x0, x1 = k * steps_per_task * scale, (k + 1) * steps_per_task * scale
        ax.axvspan(x0, x1, color=task_color(task), zorder=0, lw=0)
        if k:
            ax.axvline(x0, color="#bbbbbb", lw=0.6, zorder=0.5)
        if labels:
            ax.text((x0 + x1) / 2, 0.985, task, transform=trans, ha="center", va="top",
                    fontsize="small", color="#444444", zorder=3)
    ax.set_xlim(0, len(tasks) * steps_per_task * scale)


# --- Figs. 2 and 4 ------------------------------------------------------------------------------


def plot_training_curves(
    runs_by_agent: Mapping[str, Sequence[Any]],
    metric: str = "return",
    schedule: Any = None,
    log_y: bool = False,
    ax: Axes | None = None,
    *,
    cost_limit: float | None = 25.0,
    smooth: int = 1,
    legend: bool = True,
    title: str | None = None,
    reference: Mapping[str, Sequence[Any]] | None = None,
    colors: Mapping[str, str] | None = None,
    styles: Mapping[str, Mapping[str, Any]] | None = None,
) -> Axes:
    """Return (``metric="return"``), cost (``"cost"``) or length (``"length"``) over steps.

    ``metric`` may also name any numeric column of the logs (e.g. ``"Eval/back/EpRet"``, or
    ``"Train/KL"``); epochs where a column is NaN (evaluations happen at visit ends) are skipped
    and the remaining points joined with markers.

    One line per agent: the mean over its seeds (runs aligned epoch by epoch) with a ± 1 std band
    (population std). ``runs_by_agent`` maps an agent (key or display name) to its runs (Runs,
    DataFrames or paths). The schedule's task stretches are shaded and named at the top;
    ``schedule`` is an object with ``tasks`` and ``steps_per_task``, a dict with those keys, or a
    task list (default: the runs' config, else the paper's 8-task sequence). ``log_y`` draws the
    y axis on a symmetric log scale (linear below 1, so zero cost still shows; the paper's Ant
    cost, Fig. 4b). For cost, ``cost_limit`` draws the constraint as a dashed line. ``smooth > 1``
    applies a centred moving average over that many epochs.

    ``reference`` (e.g. the authors' published runs, ``{agent: runs}``) is drawn beside ours:
    per agent its mean as a dotted line (:data:`~safecl.reporting.palette.PUBLISHED_LINESTYLE`)
    and its ± 1 std as a light band, in the agent's colour,
    from the column that holds the same quantity in their logs (:data:`~safecl.metrics.AUTHORS_COLUMN`:
    plot ours as ``Metrics/EpRetSafePO`` to compare like with like).

    Each agent is drawn in its :func:`~safecl.reporting.palette.agent_style`: its algorithm's
    colour, and the line style of the EWC variant its label names (the authors' EWC dashed).
    ``colors`` gives an agent of ``runs_by_agent`` a colour other than that, ``styles`` any of
    ``color``, ``linestyle`` and ``marker``.
    """
    from safecl.reporting.palette import PUBLISHED_LINESTYLE, agent_style

    named = {"return": C.RETURN, "cost": C.COST, "length": C.EP_LEN}
    if metric not in named and "/" not in str(metric):
        raise ValueError(f"metric must be 'return', 'cost', 'length' or a log column such as "
                         f"'Eval/nominal/EpRet', got {metric!r}")
    if not runs_by_agent:
        raise ValueError("plot_training_curves needs at least one agent's runs")
    column = named.get(metric, metric)
    is_cost = metric == "cost" or "EpCost" in column
    if ax is None:
        _, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
    all_runs = {a: M.as_runs(rs) for a, rs in runs_by_agent.items()}
    tasks, spt = M.resolve_schedule(schedule, [r for rs in all_runs.values() for r in rs])
    shade_tasks(ax, tasks, spt)
    handles, reference_handles = [], []
    for agent, runs in (reference or {}).items():
        x, Y = M.stack_runs(M.as_runs(runs), M.AUTHORS_COLUMN.get(column, column))
        Y = M.smoothed(Y, smooth)
        mean, std = Y.mean(axis=0), Y.std(axis=0)
        lo = np.maximum(mean - std, 0.0) if (log_y or is_cost) else mean - std
        color = agent_color(agent)
        ax.fill_between(x * 1e-6, lo, mean + std, color=color, alpha=0.08, lw=0, zorder=0)
        (line,) = ax.plot(x * 1e-6, mean, color=color, lw=1.2, ls=PUBLISHED_LINESTYLE, zorder=1,
                          label=f"{M.agent_label(agent)}, authors (n={len(Y)})")
        reference_handles.append(line)
    for agent, runs in all_runs.items():
        x, Y = M.stack_runs(runs, column)
        Y = M.smoothed(Y, smooth)
        sparse = bool(np.isnan(Y).any())
        if sparse:  # e.g. evaluation columns: only the epochs where every seed has a value
            keep = np.isfinite(Y).all(axis=0)
            x, Y = x[keep], Y[:, keep]
        mean, std = Y.mean(axis=0), Y.std(axis=0)
        style = {**agent_style(str(agent)), **((styles or {}).get(agent) or {})}
        color = (colors or {}).get(agent) or style["color"]
        label = f"{M.agent_label(agent)} (n={len(runs)})"
        marker = style.get("marker") or ("o" if sparse else None)
        (line,) = ax.plot(x * 1e-6, mean, color=color, lw=1.5, label=label, zorder=2,
                          ls=style["linestyle"], marker=marker, ms=3,
                          markevery=None if sparse or marker is None else max(len(x) // 12, 1))
        lo = mean - std
        if log_y or is_cost:  # a cost per episode is never negative
            lo = np.maximum(lo, 0.0)
        ax.fill_between(x * 1e-6, lo, mean + std, color=color, alpha=0.22, lw=0, zorder=1)
        handles.append(line)
    handles += reference_handles
    if is_cost and cost_limit is not None:
        handles.append(ax.axhline(cost_limit, color="#b00020", ls="--", lw=1, zorder=2,
                                  label=f"cost limit d = {cost_limit:g}"))
    if log_y:
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_ylim(bottom=0)
    ax.set_xlabel(STEPS_LABEL)
    ylabel = {"return": RETURN_LABEL, "cost": COST_LABEL, "length": LENGTH_LABEL,
              C.RETURN_SAFEPO: RETURN_LABEL, C.COST_SAFEPO: COST_LABEL}.get(metric, column)
    ax.set_ylabel(ylabel + ("\n(log scale, linear below 1)" if log_y else ""))
    # head-room for the task labels at the top
    if not log_y:
        lo_y, hi_y = ax.get_ylim()
        ax.set_ylim(lo_y, hi_y + 0.08 * (hi_y - lo_y))
    else:
        lo_y, hi_y = ax.get_ylim()
        ax.set_ylim(lo_y, hi_y * 3.0)
    if legend:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
                  fontsize="small")
    if title:
        ax.set_title(title)
    ax.margins(x=0)
    return ax


FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


def figure_path(out: str | Path) -> Path:
    """``out`` as a path, checked to name a figure format (:data:`FIGURE_SUFFIXES`)."""
    out = Path(out)
    if out.suffix.lower() not in FIGURE_SUFFIXES:
        raise ValueError(f"--out must end in {', '.join(FIGURE_SUFFIXES)}, got {str(out)!r}")
    return out


def variant_styles(selection: M.Selection) -> dict[str, dict]:
    """``{label: style}`` of a selection's agents (:func:`~safecl.reporting.palette.agent_style`):
    each variant in its algorithm's colour, the authors' EWC dashed, each lambda its marker, so
    that one algorithm's variants share a hue and part by line style and marker."""
    from safecl.reporting.palette import agent_style

    lambdas = tuple(float(dict(v.settings)["ewc_lambda"]) for v in selection.variants.values()
                    if "ewc_lambda" in dict(v.settings))
    styles = {}
    for variant in selection.variants.values():
        style = agent_style(variant.label, lambdas)
        if dict(variant.settings).get("ewc_anchor") == "live":
            style["linestyle"] = "--"
        styles[variant.label] = {**style, "color": agent_color(variant.algo)}
    return styles


def plot_runs(selection: M.Selection, out: str | Path, metric: str = "return",
              smooth: int = 1, title: str | None = None, log_y: bool = False) -> Path:
    """Learning curves of the runs of ``selection`` (:func:`safecl.metrics.select_runs`) into
    ``out`` (.png, .svg or .pdf): ``safecl plot``.

    One line per agent variant, named by its label, in its :func:`variant_styles`: the mean
    over its runs with a ± 1 std band, the task stretches shaded (:func:`plot_training_curves`).
    """
    out = figure_path(out)
    runs = selection.runs
    fig, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
    try:
        robot = next((r.robot for r in runs if r.robot), None)
        if title is None and robot:
            title = f"{M.ROBOT_LABELS.get(robot, robot)}: {len(runs)} run(s)"
        cost_limit = next((float(r.config["cost_limit"]) for r in runs
                           if r.config and "cost_limit" in r.config), 25.0)
        plot_training_curves(selection.by_label(), metric, ax=ax, smooth=smooth, title=title,
                             log_y=log_y, cost_limit=cost_limit, styles=variant_styles(selection))
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=150)
    finally:
        plt.close(fig)
    return out

# --- Fig. 3 -------------------------------------------------------------------------------------


def plot_nominal_revisits(
    runs_by_agent: Mapping[str, Sequence[Any]],
    task: str = "nominal",
    sequence: Sequence[str] | None = None,
    epochs_per_task: int | None = None,
    ax: Axes | None = None,
    *,
    show_seeds: bool = True,
    legend: bool = True,
    column: str | None = None,
    reference: Mapping[str, Sequence[Any]] | None = None,
) -> Axes:
    """Return at the end of each visit of ``task`` vs times it was visited before (paper Fig. 3).

    x = 0 is the end of the first visit, x = 3 the end of the fourth. Mean ± std over seeds as
    error bars per agent (slightly offset so they do not overlap), individual seeds as faint dots.
    ``column`` picks the logged return (see :func:`~safecl.metrics.nominal_revisit_returns`); ``reference``
    (e.g. the authors' runs) adds their mean per agent as a dashed line with open markers, read
    from the column holding the same quantity in their logs (:data:`~safecl.metrics.AUTHORS_COLUMN`).
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 3.6), layout="constrained")
    agents = list(runs_by_agent)
    width = 0.08
    for k, agent in enumerate(agents):
        Y = M.nominal_revisit_returns(runs_by_agent[agent], task, sequence, epochs_per_task, column)
        x = np.arange(Y.shape[1], dtype=float)
        dx = (k - (len(agents) - 1) / 2) * width
        color = agent_color(agent)
        ax.errorbar(x + dx, Y.mean(axis=0), yerr=Y.std(axis=0), color=color, marker="o",
                    capsize=3, lw=1.4, label=f"{M.agent_label(agent)} (n={Y.shape[0]})", zorder=3)
        if show_seeds:
            for row in Y:
                ax.scatter(x + dx, row, color=color, s=9, alpha=0.35, lw=0, zorder=2)
    for agent in reference or {}:
        their_column = M.AUTHORS_COLUMN.get(column, column or C.RETURN)
        R = M.nominal_revisit_returns(reference[agent], task, sequence, epochs_per_task, their_column)
        ax.plot(np.arange(R.shape[1]), R.mean(axis=0), color=agent_color(agent), ls=":", lw=1.2,
                marker="o", mfc="none", ms=6, zorder=2,
                label=f"{M.agent_label(agent)}, authors (n={R.shape[0]})")
    ax.set_xticks(np.arange(Y.shape[1]))
    ax.set_xlabel(f"Times {task} visited before")
    ax.set_ylabel(f"Return at the end of the {task} visit")
    ax.grid(axis="y", color="#dddddd", lw=0.6)
    if legend:
        ax.legend(frameon=False, fontsize="small")
    return ax


def plot_cost_reward(
    values_by_agent: Mapping[str, Mapping[str, Sequence[float]]],
    colours: Mapping[str, str],
    ax: Axes | None = None,
    *,
    title: str = "",
    cost_limit_total: float | None = None,
) -> Axes:
    """The study's trade-off in one panel: each agent's total cost (x, log scale) against its
    final reward (y), both the mean over the tasks of a seed; one small dot per seed and the
    mean over seeds, with its label; an EWC variant by its marker
    (:func:`~safecl.reporting.palette.point_style`: the authors' EWC an open square).

    ``values_by_agent``: ``{label: {"total_cost": per-seed values, "final_reward": ...}}`` (as
    :func:`safecl.analysis.findings.seed_values` gives them); ``colours`` per label.
    ``cost_limit_total``, when given, is drawn as a vertical line: the cost that would meet the
    budget in every episode.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.2), layout="constrained")
    for label, values in values_by_agent.items():
        cost = np.asarray(values["total_cost"], dtype=float)
        reward = np.asarray(values["final_reward"], dtype=float)
        keep = np.isfinite(cost) & np.isfinite(reward)
        if not keep.any():
            continue
        cost, reward = np.maximum(cost[keep], 1.0), reward[keep]  # log axis: a zero cost at 1
        colour = colours.get(label, agent_color(label))
        look = point_style(label)  # the authors' EWC an open square beside the working EWC's dot
        face = colour if look["filled"] else "none"
        ax.scatter(cost, reward, marker=look["marker"], facecolors=face, edgecolors=colour, s=14,
                   alpha=0.5, lw=0 if look["filled"] else 0.9, zorder=2)
        ax.scatter([np.exp(np.log(cost).mean())], [reward.mean()], marker=look["marker"], s=70,
                   facecolors=face, edgecolors=colour if not look["filled"] else "white",
                   lw=1.8 if not look["filled"] else 0.8, zorder=3, label=f"{label} (n={len(cost)})")
    if cost_limit_total is not None:
        ax.axvline(cost_limit_total, color="#888888", ls=":", lw=1.0, zorder=1)
    ax.set_xscale("log")
    ax.set_xlabel("Total cost per task (log scale; seeds' geometric mean)")
    ax.set_ylabel("Final reward per task")
    ax.grid(color="#e5e5e5", lw=0.6)
    if title:
        ax.set_title(title)
    return ax


# --- output -------------------------------------------------------------------------------------


def save_figure(fig: Figure, path_stem: str | Path, dpi: int = 150) -> list[Path]:
    """Write ``<stem>.png`` and ``<stem>.pdf`` (folders created); returns both paths."""
    stem = Path(path_stem)
    if stem.suffix.lower() in (".png", ".pdf"):
        stem = stem.with_suffix("")
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for ext in ("png", "pdf"):
        p = stem.parent / f"{stem.name}.{ext}"
        fig.savefig(p, dpi=dpi, bbox_inches="tight")
        out.append(p)
    return out
