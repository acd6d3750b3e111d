"""Tests of safecl.reporting.lambda_plots: the EWC lambda study's figures, from the published logs
and from our own log format."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402
# the sibling test module's helpers: a run in our log format, a saved figure checked
from test_plots import _our_run, _saved  # noqa: E402

from safecl import columns as C  # noqa: E402
from safecl import metrics as M  # noqa: E402
from safecl.reporting import lambda_plots  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def test_lambda_figures(published_logs, tmp_path):
    runs = M.load_published_lambda_runs(published_logs)
    fig, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
    lambda_plots.plot_lambda_nominal(runs, ax=ax)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "λ = 10" in labels and any("stopped at epoch 15" in s for s in labels)
    _saved(fig, tmp_path / "lambda_nominal")
    finals = M.lambda_final_returns(runs)
    assert finals["lambda"].tolist() == [0.5, 1.0, 5.0, 10.0, 25.0, 100.0]
    assert finals.complete.tolist() == [True, True, True, True, False, True]
    lam10 = runs[10.0].progress
    assert finals.loc[3, "nominal"] == pytest.approx(lam10[C.SAFEPO_NOMINAL_EVAL_RETURN].iloc[-1])
    fig, ax = plt.subplots(layout="constrained")
    lambda_plots.plot_lambda_tradeoff(runs, ax=ax)
    _saved(fig, tmp_path / "lambda_tradeoff")


def test_lambda_nominal_from_our_format():
    runs = {lam: _our_run(lam) for lam in (1.0, 10.0)}
    fig, ax = plt.subplots(layout="constrained")
    lambda_plots.plot_lambda_nominal(runs, epochs_per_task=4, ax=ax)
    finals = M.lambda_final_returns(runs, epochs_per_task=4)
    assert finals["nominal"].tolist() == [21.0, 30.0] and finals["second"].tolist() == [19.0, 10.0]


def test_lambda_figures_draw_the_seed_spread_and_mark_the_choice_they_are_given():
    # two seeds a lambda: the same curves shifted by 0 and 2 (mean +1, population std 1)
    def shifted(lam, by):
        run = _our_run(lam)
        progress = run.progress.assign(**{"Eval/nominal/EpRet": run.progress["Eval/nominal/EpRet"] + by,
                                          "Eval/back/EpRet": run.progress["Eval/back/EpRet"] + by})
        return M.Run(progress=progress, config=run.config, name=f"{run.name}+{by}")
    runs = {lam: [shifted(lam, 0), shifted(lam, 2)] for lam in (1.0, 5.0, 10.0)}
    fig, ax = plt.subplots(layout="constrained")
    lambda_plots.plot_lambda_nominal(runs, epochs_per_task=4, ax=ax, chosen=5.0)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["λ = 1, 2 seeds", "λ = 5 (the rule's choice), 2 seeds", "λ = 10, 2 seeds"]
    chosen = next(line for line in ax.lines if line.get_label().startswith("λ = 5"))
    assert chosen.get_linewidth() > max(l.get_linewidth() for l in ax.lines if l is not chosen)
    assert list(chosen.get_ydata())[:2] == [11.0, 21.0]  # the mean over the seeds
    assert len(ax.collections) >= 3  # a band per lambda (after the task shading)
    # markers of their own, colours from PPO+EWC's in shades
    assert len({line.get_marker() for line in ax.lines if line.get_label().startswith("λ")}) == 3
    fig, ax = plt.subplots(layout="constrained")
    lambda_plots.plot_lambda_tradeoff(runs, epochs_per_task=4, ax=ax, last=1, chosen=5.0)
    texts = [t.get_text() for t in ax.texts]
    assert "λ = 5\nthe rule's choice" in texts and "λ = 10" in texts
