"""The frontier's figure: one panel per arm, each arm's own points in colour, the others in grey."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
from matplotlib.collections import PathCollection

from safecl.reporting.frontier import ARM_STYLES, REFERENCE_STYLE, plot_frontier


def _table() -> pd.DataFrame:
    rows = []
    for arm, shift in (("today", 0.0), ("normaliser-anchored", 100.0)):
        for lam in (0.0, 1.0, 10.0):
            rows.append({"arm": arm, "lambda": lam, "plasticity": 1000 - 50 * lam + shift,
                         "retention": 500 + 100 * lam + shift, "plasticity_low": np.nan,
                         "plasticity_high": np.nan, "retention_low": 400.0, "retention_high": 600.0})
    return pd.DataFrame(rows)


def test_one_panel_per_arm_with_its_points_in_its_colour_and_the_control_ringed():
    table = _table()
    fig = plot_frontier(table, {"today": "today's EWC"}, control=("today", 0.0), choice=("today", 1.0))
    axes = fig.axes
    assert [ax.get_title() for ax in axes] == ["today's EWC", "normaliser-anchored"]
    for ax, arm in zip(axes, ["today", "normaliser-anchored"]):
        coloured = [line for line in ax.lines if line.get_color() == ARM_STYLES[arm]["color"]
                    and line.get_marker() == ARM_STYLES[arm]["marker"]]  # not the bars' caps
        grey = [line for line in ax.lines if line.get_color() == "0.75"]
        assert len(coloured) == 1 and len(grey) == 1
        mine = table[table["arm"] == arm]
        np.testing.assert_array_equal(coloured[0].get_xdata(), mine["plasticity"])
        assert {t.get_text() for t in ax.texts} == {"0", "1", "10"}
        rings = [c for c in ax.collections if isinstance(c, PathCollection)]  # not the error bars
        assert len(rings) == 2
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == ["PPO (lambda 0)", "the rule's choice"]
    # shared axes: every point of every arm is in view in each panel
    assert axes[0].get_xlim() == axes[1].get_xlim()


def test_the_choice_at_the_control_is_named_once():
    fig = plot_frontier(_table(), {}, control=("today", 0.0), choice=("today", 0.0))
    names = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert names == ["PPO (lambda 0), the rule's choice"]


def test_a_reference_agent_is_a_black_cross_in_every_panel_and_named_once():
    refs = pd.DataFrame([{"agent": "cpo", "seeds": 3, "retention": 800.0, "retention_low": 700.0,
                          "retention_high": 900.0, "plasticity": 600.0, "plasticity_low": 500.0,
                          "plasticity_high": 650.0}])
    fig = plot_frontier(_table(), {"cpo": "CPO"}, control=("today", 0.0), references=refs)
    for ax in fig.axes:
        crosses = [line for line in ax.lines if line.get_marker() == REFERENCE_STYLE["marker"]]
        assert len(crosses) == 1 and list(crosses[0].get_xdata()) == [600.0]
        assert list(crosses[0].get_ydata()) == [800.0]
    assert sorted(t.get_text() for t in fig.axes[0].get_legend().get_texts()) == ["CPO", "PPO (lambda 0)"]


def test_three_arms_take_two_rows_and_the_legend_takes_the_empty_place():
    table = pd.concat([_table(), _table().query("arm == 'today'").assign(arm="normaliser-anchored-std-free")])
    fig = plot_frontier(table, {}, control=("today", 0.0))
    panels, spare = fig.axes[:3], fig.axes[3]
    assert [ax.get_title() for ax in panels] == ["today", "normaliser-anchored", "normaliser-anchored-std-free"]
    assert not spare.axison and [t.get_text() for t in spare.get_legend().get_texts()] == ["PPO (lambda 0)"]
    assert all(ax.get_legend() is None for ax in panels)
