"""Tests of safecl.reporting.diagnostic_plots: the epoch-time breakdown (the validation figure is
tested with the validation runner, in tests/analysis/test_validation.py)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from safecl.reporting import diagnostic_plots  # noqa: E402


def test_epoch_breakdown_stacks_every_phase_and_labels_the_totals():
    breakdown = pd.DataFrame({"physics": [2.0, 1.0], "update": [3.0, 0.5]},
                             index=["ant ppo: plain", "ant ppo: fast"])
    ax = diagnostic_plots.plot_epoch_breakdown(breakdown)
    assert len(ax.patches) == 4
    assert [t.get_text().strip() for t in ax.texts] == ["5.00 s", "1.50 s"]
    widths = sorted(round(p.get_width(), 3) for p in ax.patches)
    assert widths == [0.5, 1.0, 2.0, 3.0]
    assert {t.get_text() for t in ax.get_legend().get_texts()} == {"physics", "update"}
    plt.close(ax.figure)
