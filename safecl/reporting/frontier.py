"""The EWC frontier on the page: its figure (retention against plasticity, a panel per arm with
a line through its lambdas) and its table."""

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


def _arm_style(arm: str) -> dict:
    return dict(ARM_STYLES.get(arm, {"color": "0.4", "marker": "o", "linestyle": "-"}))


def _ring(ax, table: pd.DataFrame, point, text: str, marker: str) -> None:
    hit = table[(table["arm"] == point[0]) & (table["lambda"] == point[1])]
    if len(hit):
        ax.scatter(hit["plasticity"], hit["retention"], s=200, marker=marker, facecolors="none",
                   edgecolors="black", linewidths=1.5, zorder=5, label=text)


REFERENCE_STYLE = {"color": "black", "marker": "X", "markersize": 8, "linestyle": "none"}
"""The reference agents' points (CPO): black crosses, in every panel."""


def _bars(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    x, y = frame["plasticity"].to_numpy(), frame["retention"].to_numpy()
    xerr = np.abs(np.vstack([x - frame["plasticity_low"], frame["plasticity_high"] - x]))
    yerr = np.abs(np.vstack([y - frame["retention_low"], frame["retention_high"] - y]))
    return x, y, np.nan_to_num(xerr), np.nan_to_num(yerr)


def plot_frontier(table: pd.DataFrame, labels: Mapping[str, str], choice=None, control=None,
                  references: pd.DataFrame | None = None):
    """The frontier as one panel per arm, on shared axes: in each, that arm's points of ``table``
    (:func:`safecl.analysis.frontier.point_table`) at (plasticity, retention) with their seed
    intervals as error bars, joined in lambda order and labelled with lambda; the other arms as
    grey lines without bars, for reference; ``control`` and ``choice`` ((arm, lambda)) ringed in
    every panel, and each agent of ``references`` (:func:`safecl.analysis.frontier.reference_table`)
    a black cross with its bars; these named in one legend, in the grid's empty place if it has
    one. Two panels a row. Returns the figure."""
    import matplotlib.pyplot as plt

    arms = list(dict.fromkeys(table["arm"]))
    columns = min(2, len(arms))  # two panels a row: three in one row are too small on the page
    rows = -(-len(arms) // columns)
    fig, grid = plt.subplots(rows, columns, figsize=(5.2 * columns, 4.4 * rows), sharex=True,
                             sharey=True, squeeze=False)
    panels, spare = grid.ravel()[: len(arms)], grid.ravel()[len(arms):]
    marks = [(control, "PPO (lambda 0)", "o"), (choice, "the rule's choice", "D")]
    if choice is not None and choice == control:
        marks = [(control, "PPO (lambda 0), the rule's choice", "o")]
    for ax, arm in zip(panels, arms):
        for other in arms:
            if other != arm:
                rest = table[table["arm"] == other].sort_values("lambda")
                ax.plot(rest["plasticity"], rest["retention"], color="0.75", linewidth=0.9,
                        marker=".", markersize=3, zorder=1)
        group = table[table["arm"] == arm].sort_values("lambda")
        style = _arm_style(arm)
        x, y, xerr, yerr = _bars(group)
        ax.errorbar(x, y, xerr=xerr, yerr=yerr, capsize=2, linewidth=1.2, markersize=5,
                    elinewidth=0.8, zorder=3, **style)
        for k in range(0 if references is None else len(references)):
            ref = references.iloc[[k]]
            rx, ry, rxerr, ryerr = _bars(ref)
            agent = ref["agent"].iloc[0]
            ax.errorbar(rx, ry, xerr=rxerr, yerr=ryerr, capsize=2, elinewidth=0.8, zorder=4,
                        label=labels.get(agent, agent), **REFERENCE_STYLE)
        for k, (lam, xi, yi) in enumerate(zip(group["lambda"], x, y)):
            # neighbours in lambda often sit close: their labels go above and below in turn
            ax.annotate(f"{lam:g}", (xi, yi), textcoords="offset points", fontsize=8,
                        xytext=(5, 5) if k % 2 == 0 else (5, -11), color=style["color"])
        for point, text, marker in marks:
            if point is not None:
                _ring(ax, table, point, text, marker)
        ax.set_title(labels.get(arm, arm), fontsize=11, color=style["color"])
        ax.set_xlabel("plasticity: final return on back")
        ax.xaxis.set_tick_params(labelbottom=True)  # a panel above an empty place has no axis below it
        ax.grid(alpha=0.3)
    for ax in grid[:, 0]:
        ax.set_ylabel("retention: final return on nominal")
    handles, names = panels[0].get_legend_handles_labels()
    for ax in spare:  # an empty place of the grid holds the legend
        ax.axis("off")
    if handles:
        (spare[0] if len(spare) else panels[0]).legend(handles, names, loc="center" if len(spare) else "lower left",
                                                       fontsize=10)
    fig.tight_layout()
    return fig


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
