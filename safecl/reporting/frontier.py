"""The EWC frontier on the page: its figure (retention against plasticity, one line per arm
through its lambdas) and its table."""

from __future__ import annotations

from typing import Mapping

import numpy as np
import pandas as pd

from safecl.sigfig import sig

ARM_STYLES: Mapping[str, dict] = {
    "today": {"color": "#de8f05", "marker": "o", "linestyle": "-"},
    "normaliser-anchored": {"color": "#0173b2", "marker": "s", "linestyle": "--"},
    "normaliser-anchored-std-free": {"color": "#029e73", "marker": "^", "linestyle": ":"},
}
"""Per arm: PPO+EWC's colour for today's EWC, the others from the same colour-blind palette, and
a line style and marker of its own so that the arms part in grey print too."""


def plot_frontier(table: pd.DataFrame, labels: Mapping[str, str], ax=None, choice=None,
                  control=None):
    """Each point of ``table`` (:func:`safecl.analysis.frontier.point_table`) at (plasticity,
    retention), with its seed intervals as error bars, joined in lambda order within its arm and
    labelled with lambda at the ends; ``choice`` and ``control`` ((arm, lambda)) ringed and named."""
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    for arm, group in table.groupby("arm", sort=False):
        group = group.sort_values("lambda")
        style = ARM_STYLES.get(arm, {"color": "0.4", "marker": "o", "linestyle": "-"})
        x, y = group["plasticity"].to_numpy(), group["retention"].to_numpy()
        xerr = np.abs(np.vstack([x - group["plasticity_low"], group["plasticity_high"] - x]))
        yerr = np.abs(np.vstack([y - group["retention_low"], group["retention_high"] - y]))
        ax.errorbar(x, y, xerr=np.nan_to_num(xerr), yerr=np.nan_to_num(yerr), label=labels.get(arm, arm),
                    capsize=2, linewidth=1.2, markersize=5, **style)
        for (lam, xi, yi) in zip(group["lambda"], x, y):
            ax.annotate(f"{lam:g}", (xi, yi), textcoords="offset points", xytext=(4, 4), fontsize=9,
                        color=style["color"])
    marks = [(control, "PPO (lambda 0)"), (choice, "the rule's choice")]
    if choice is not None and choice == control:
        marks = [(control, "PPO (lambda 0), the rule's choice")]
    for point, text in marks:
        if point is None:
            continue
        hit = table[(table["arm"] == point[0]) & (table["lambda"] == point[1])]
        if len(hit):
            ax.scatter(hit["plasticity"], hit["retention"], s=180, facecolors="none",
                       edgecolors="black", linewidths=1.5, zorder=5)
            ax.annotate(text, (hit["plasticity"].iloc[0], hit["retention"].iloc[0]),
                        textcoords="offset points", xytext=(8, -14), fontsize=10)
    ax.set_xlabel("plasticity: final return on back (learnt second)")
    ax.set_ylabel("retention: final return on nominal (learnt first)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=10, loc="best")
    return ax


def _with_interval(row: pd.Series, name: str, digits: int = 3) -> str:
    low, high = row[f"{name}_low"], row[f"{name}_high"]
    mean = sig(row[name], digits)
    return mean if low != low else f"{mean} [{sig(low, digits)}, {sig(high, digits)}]"


FRONTIER_COLUMNS = ("lambda", "seeds", "retention", "plasticity", "weight drift", "log-std move",
                    "normaliser shift", "normaliser share")


def frontier_points_table(table: pd.DataFrame):
    """One arm's rows of :func:`safecl.analysis.frontier.point_table` for the page: human column
    names, 3 significant figures, intervals beside retention, plasticity and the normaliser share
    (the drift columns as means, to fit the page's column)."""
    shown = pd.DataFrame({
        "lambda": [f"{lam:g}" for lam in table["lambda"]],
        "seeds": table["seeds"].astype(int).to_numpy(),
        "retention": [_with_interval(r, "retention") for _, r in table.iterrows()],
        "plasticity": [_with_interval(r, "plasticity") for _, r in table.iterrows()],
        "weight drift": [sig(v, 2) for v in table["weight_drift"]],
        "log-std move": [sig(v, 2) for v in table["log_std_move"]],
        "normaliser shift": [sig(v, 2) for v in table["normaliser_shift"]],
        "normaliser share": [_with_interval(r, "normaliser_share", 2) for _, r in table.iterrows()],
    }, columns=list(FRONTIER_COLUMNS))
    return shown.style.hide(axis="index")
