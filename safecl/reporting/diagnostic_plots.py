"""Diagnostic figures: our runs against the authors' (validation) and where an epoch's time goes.

- :func:`plot_validation` (panels in :data:`VALIDATION_PANELS`): our seeds against the authors'
  published seeds over the first epochs, one row per agent, one panel per logged quantity (the
  validation chapter);
- :func:`plot_epoch_breakdown` (colours in :data:`PHASE_COLORS`): seconds of an epoch by phase as
  stacked bars (the Performance chapter).

Neither is a figure of the paper: they check the implementation (does it learn as the authors'
does, what does an epoch cost), so they sit apart from the paper's figures in
:mod:`safecl.reporting.plots`, whose agent colours and axis labels they use.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from safecl import columns as C
from safecl import metrics as M
from safecl.reporting.plots import COST_LABEL, RETURN_LABEL, STEPS_LABEL, agent_color
from safecl.sigfig import sig


VALIDATION_PANELS: Mapping[str, tuple[str, str | None, str]] = MappingProxyType({
    "return": (C.RETURN_SAFEPO, C.RETURN, RETURN_LABEL),
    "cost": (C.COST_SAFEPO, C.COST, COST_LABEL),
    "stop_iter": (C.STOP_ITER, C.STOP_ITER, "PPO passes (StopIter)"),
    "kl": (C.KL, C.KL, "KL of the update"),
    "policy_std": (C.POLICY_STD, None, "Policy std (mean over actions)"),
    "reward_critic_loss": (C.LOSS_REWARD_CRITIC, C.LOSS_REWARD_CRITIC,
                           "Reward critic loss"),
})
"""Panels of :func:`plot_validation`: (our column, the authors' column or None, axis label)."""
PANELS_PER_ROW = 2
"""Panels side by side in :func:`plot_validation`: two fit the book's column with type of 10 px."""
VALIDATION_WIDTH = 10.0
"""Inches: 720 px at the inline figures' 72 dpi, within the book's 740-px column (not shrunk)."""


def plot_validation(
    ours: Mapping[str, Sequence[M.Run]],
    published: Mapping[str, Sequence[M.Run]],
    panels: Sequence[str] = ("return", "cost", "kl", "policy_std"),
    epochs: int = 50,
    cost_limit: float | None = 25.0,
) -> Figure:
    """Our seeds against the authors' seeds over the first ``epochs`` epochs, one row per agent.

    Each panel shows the authors' mean (dotted) and their range over seeds (band), our mean
    (solid) and each of our seeds (thin lines), two panels a row. Our return and cost are logged as SafePO logs them
    (:data:`safecl.columns.RETURN_SAFEPO`); panels the authors did not log show ours alone.
    """
    agents = list(ours)
    columns = min(len(panels), PANELS_PER_ROW)
    per_agent = -(-len(panels) // columns)
    fig, axes = plt.subplots(per_agent * len(agents), columns,
                             figsize=(VALIDATION_WIDTH, 3.3 * per_agent * len(agents)), squeeze=False)
    for row, agent in enumerate(agents):
        color = agent_color(agent)
        for k, panel in enumerate(panels):
            ax = axes[row * per_agent + k // columns, k % columns]
            mine_col, their_col, label = VALIDATION_PANELS[panel]
            theirs = [r for r in published.get(agent, ()) if their_col and their_col in r.progress]
            if theirs:
                x, ys = M.stack_runs(theirs, their_col)
                x, ys = x[:epochs] / 1e6, ys[:, :epochs]
                ax.fill_between(x, ys.min(0), ys.max(0), color="0.6", alpha=0.3, lw=0,
                                label=f"authors: range of {len(theirs)} seeds")
                ax.plot(x, ys.mean(0), color="0.25", ls=":", lw=1.8, label="authors: mean")
            mine = [r for r in ours[agent] if mine_col in r.progress]
            if mine:
                x, ys = M.stack_runs(mine, mine_col)
                x, ys = x[:epochs] / 1e6, ys[:, :epochs]
                for y in ys:
                    ax.plot(x, y, color=color, lw=0.7, alpha=0.6)
                ax.plot(x, ys.mean(0), color=color, lw=2, label=f"safecl: mean of {len(mine)} seeds")
            if panel == "cost" and cost_limit is not None:
                ax.axhline(cost_limit, color="firebrick", ls="--", lw=1)
            ax.set_title(f"{M.agent_label(agent)}: {label}", fontsize=11)
            ax.tick_params(labelsize=10)
            ax.grid(alpha=0.3)
            ax.set_xlabel(STEPS_LABEL, fontsize=10)
            if row == 0 and k == 0:
                ax.legend(fontsize=10)
        for k in range(len(panels), per_agent * columns):  # an odd panel count leaves one empty
            axes[row * per_agent + k // columns, k % columns].set_visible(False)
    fig.tight_layout()
    return fig


PHASE_COLORS = MappingProxyType({
    "physics": "#4c72b0", "inference": "#dd8452", "buffer": "#937860", "update": "#55a868",
    "fisher": "#c44e52", "evaluation": "#8172b3", "logging": "#8c8c8c",
})
"""One colour per phase of an epoch (:func:`plot_epoch_breakdown`)."""


def plot_epoch_breakdown(breakdown: pd.DataFrame, ax: Axes | None = None) -> Axes:
    """Horizontal stacked bars: seconds of an epoch by phase, one bar per row of ``breakdown``
    (columns: phases, as :func:`safecl.analysis.benchmarks.benchmark_breakdown` gives them)."""
    if ax is None:
        _, ax = plt.subplots(figsize=(9, 0.5 * len(breakdown) + 1.5))
    left = np.zeros(len(breakdown))
    labels = list(breakdown.index)
    for phase in breakdown.columns:
        values = breakdown[phase].to_numpy(dtype=float)
        ax.barh(labels, values, left=left, color=PHASE_COLORS.get(phase), label=phase)
        left += values
    for y, total in enumerate(left):
        ax.text(total, y, f" {sig(total)} s", va="center", fontsize=10)
    ax.invert_yaxis()
    ax.set_xlabel("seconds per epoch (20,000 steps; whole-run mean)")
    ax.set_xlim(0, left.max() * 1.15 if len(left) else 1)
    ax.legend(loc="lower right", fontsize=10, ncol=2)
    ax.grid(axis="x", alpha=0.3)
    return ax


def plot_seed_batch_times(rows: Sequence[dict], labels: Mapping[str, str], algos: Mapping[str, str],
                          ax: Axes | None = None) -> Axes:
    """Run-hours per seed against the seeds trained in one process (``benchmarks/
    seed_batch_training.py``'s rows): one line per agent (``labels``), in its algorithm's colour
    (``algos``), a marker per robot, and each robot's single-core floor as a grey dashed line."""
    from safecl.reporting.palette import agent_color

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    markers = {"halfcheetah": "o", "ant": "s"}
    for agent in dict.fromkeys(r["agent"] for r in rows):
        mine = sorted((r for r in rows if r["agent"] == agent), key=lambda r: r["seeds"])
        ax.plot([r["seeds"] for r in mine], [r["run_hours_per_seed"] for r in mine],
                marker=markers.get(mine[0]["robot"], "^"), color=agent_color(algos[agent]),
                label=labels.get(agent, agent))
    for robot in dict.fromkeys(r["robot"] for r in rows):
        floor = next(r["floor_run_hours"] for r in rows if r["robot"] == robot)
        ax.axhline(floor, color="0.5", ls="--", lw=1)
        ax.annotate(f"{M.ROBOT_LABELS.get(robot, robot)} floor", (1, floor), xytext=(2, 2),
                    textcoords="offset points", color="0.35", fontsize=9)
    seeds = sorted({r["seeds"] for r in rows})
    ax.set_xscale("log", base=2)
    ax.set_xticks(seeds, [str(s) for s in seeds])
    ax.set_xlabel("seeds trained in one process")
    ax.set_ylabel("run-hours per seed (400 epochs)")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=9)
    return ax
