"""Tests of safecl.reporting.plots: the paper's figures from the published logs, and from our own log format."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from safecl import columns as C  # noqa: E402
from safecl import metrics as M  # noqa: E402
from safecl.reporting import palette, plots  # noqa: E402
from safecl.algorithms import ALGORITHMS  # noqa: E402
from safecl.study import PAPER_SEQUENCE  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def cheetah(published_logs):
    return M.load_published_runs(published_logs, "halfcheetah")


@pytest.fixture(scope="module")
def ant(published_logs):
    return M.load_published_runs(published_logs, "ant")


def _saved(fig, stem):
    paths = plots.save_figure(fig, stem)
    assert [p.suffix for p in paths] == [".png", ".pdf"]
    for p in paths:
        assert p.is_file() and p.stat().st_size > 10_000, p
    return paths


def test_fig2_halfcheetah_curves(cheetah, tmp_path):
    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, layout="constrained")
    plots.plot_training_curves(cheetah, "return", ax=a, title="HalfCheetah")
    plots.plot_training_curves(cheetah, "cost", ax=b, legend=False)
    assert a.get_xlim() == (0.0, 8.0)
    assert a.get_xlabel() == plots.STEPS_LABEL and "return" in a.get_ylabel().lower()
    texts = [t.get_text() for t in a.texts]
    assert texts == list(PAPER_SEQUENCE)
    assert len(a.patches) >= 8  # one shaded span per task
    labels = [t.get_text() for t in a.get_legend().get_texts()]
    assert labels == ["CPO (n=5)", "PPO+EWC (n=5)", "Safe EWC (n=5)"]
    colors = [h.get_color() for h in a.get_legend().legend_handles]
    assert colors == [palette.AGENT_COLORS[k] for k in ("cpo", "ppo-ewc", "safe-ewc")]
    _saved(fig, tmp_path / "fig2")


def test_fig4_ant_cost_log_scale(ant, tmp_path):
    fig, ax = plt.subplots(figsize=(9, 3.6), layout="constrained")
    plots.plot_training_curves(ant, "cost", log_y=True, ax=ax)
    assert ax.get_yscale() == "symlog"
    assert any("cost limit" in t.get_text() for t in ax.get_legend().get_texts())
    _saved(fig, tmp_path / "fig4b")
    fig, ax = plt.subplots(figsize=(9, 3.6), layout="constrained")
    plots.plot_training_curves(ant, "return", ax=ax)
    _saved(fig, tmp_path / "fig4a.png")  # a suffix is replaced


def test_fig3_nominal_revisits(cheetah, tmp_path):
    values = M.nominal_revisit_returns(cheetah["cpo"], sequence=PAPER_SEQUENCE, epochs_per_task=50)
    assert values.shape == (5, 4)
    last = [r.progress[C.RETURN].iloc[-1] for r in cheetah["cpo"]]
    assert values[:, 3] == pytest.approx(last)
    fig, ax = plt.subplots(layout="constrained")
    plots.plot_nominal_revisits(cheetah, sequence=PAPER_SEQUENCE, epochs_per_task=50, ax=ax)
    assert list(ax.get_xticks()) == [0, 1, 2, 3]
    assert "visited" in ax.get_xlabel()
    _saved(fig, tmp_path / "fig3")


def _our_run(lam: float, seed: int = 0) -> M.Run:
    """A run in this project's format: two tasks of 4 epochs, per-task eval columns."""
    n = 8
    rng = np.random.default_rng(seed)
    df = pd.DataFrame({
        C.RETURN: np.linspace(0, 100, n) + rng.normal(0, 1, n),
        C.COST: np.abs(rng.normal(10, 2, n)),
        C.EP_LEN: 1000.0,
        C.EPOCH: np.arange(1, n + 1),
        C.TOTAL_STEPS: np.arange(1, n + 1) * 1000,
        C.TASK_NAME: ["nominal"] * 4 + ["back"] * 4,
        C.TASK_INDEX: [0] * 4 + [1] * 4,
        "Eval/nominal/EpRet": [10, 20, 30, 40, 35 + lam, 30 + lam, 25 + lam, 20 + lam],
        "Eval/back/EpRet": [math.nan] * 4 + [5, 10, 15, 20 - lam],
    })
    cfg = {"algo": "ppo-ewc", "robot": "halfcheetah", "seed": seed, "steps_per_epoch": 1000,
           "schedule": {"tasks": ["nominal", "back"], "steps_per_task": 4000}}
    return M.Run(progress=df, config=cfg, name=f"lam{lam}")


def test_our_format_figures(tmp_path):
    fig, ax = plt.subplots(layout="constrained")
    plots.plot_training_curves({"PPO+EWC": [_our_run(1.0, s) for s in range(3)]}, ax=ax)
    assert ax.get_xlim() == (0.0, 0.008)  # schedule from the config
    fig, ax = plt.subplots(layout="constrained")
    plots.plot_nominal_revisits({"ppo-ewc": [_our_run(1.0, s) for s in range(3)]}, ax=ax)
    # eval at the end of the single nominal visit
    assert M.nominal_revisit_returns([_our_run(1.0)]).tolist() == [[40.0]]
    with pytest.raises(ValueError, match="metric"):
        plots.plot_training_curves({"cpo": [_our_run(1.0)]}, metric="speed")


def test_training_curves_take_a_colour_per_label_over_the_agents_own():
    runs = [_our_run(1.0, s) for s in range(2)]
    fig, ax = plt.subplots()
    plots.plot_training_curves({"PPO+EWC, one": runs, "PPO+EWC": runs}, ax=ax,
                               colors={"PPO+EWC, one": "#123456"})
    by_label = {line.get_label(): line.get_color() for line in ax.lines}
    assert by_label["PPO+EWC, one (n=2)"] == "#123456"
    assert by_label["PPO+EWC (n=2)"] == ALGORITHMS["ppo-ewc"].colour


def test_training_curves_draw_the_authors_runs_beside_ours_from_their_column(cheetah):
    # "Ours": the authors' runs relabelled as our SafePO column, shifted by +1000 so the two
    # means are told apart; the reference is read from the authors' Metrics/EpRet.
    ours = {a: [M.Run(progress=r.progress.assign(**{C.RETURN_SAFEPO: r.progress[C.RETURN] + 1000.0}),
                      config=r.config) for r in runs] for a, runs in cheetah.items()}
    fig, ax = plt.subplots()
    plots.plot_training_curves(ours, C.RETURN_SAFEPO, ax=ax, reference={"cpo": cheetah["cpo"]})
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["CPO (n=5)", "PPO+EWC (n=5)", "Safe EWC (n=5)", "CPO, authors (n=5)"]
    theirs = [line for line in ax.lines if line.get_linestyle() == ":" and line.get_label().endswith("authors (n=5)")]
    mine = [line for line in ax.lines if line.get_label() == "CPO (n=5)"]
    assert len(theirs) == 1 and theirs[0].get_color() == mine[0].get_color()
    np.testing.assert_allclose(mine[0].get_ydata() - theirs[0].get_ydata(), 1000.0)
    assert "return" in ax.get_ylabel().lower()


def test_fig3_with_the_authors_runs_reads_the_column_asked_for(cheetah):
    ours = {"cpo": [M.Run(progress=r.progress.assign(**{C.RETURN_SAFEPO: r.progress[C.RETURN] - 500.0}),
                          config=r.config) for r in cheetah["cpo"]]}
    fig, ax = plt.subplots()
    plots.plot_nominal_revisits(ours, ax=ax, column=C.RETURN_SAFEPO, reference={"cpo": cheetah["cpo"]})
    theirs = [line for line in ax.lines if line.get_label() == "CPO, authors (n=5)"][0]
    expected = M.nominal_revisit_returns(cheetah["cpo"], column=C.RETURN).mean(axis=0)
    np.testing.assert_allclose(theirs.get_ydata(), expected)
    mine = M.nominal_revisit_returns(ours["cpo"], column=C.RETURN_SAFEPO).mean(axis=0)
    np.testing.assert_allclose(mine, expected - 500.0)
    assert len(theirs.get_xdata()) == 4  # the paper's four nominal visits


def test_cost_reward_draws_a_dot_per_seed_and_the_mean_with_its_seed_count():
    import matplotlib

    matplotlib.use("Agg")
    from safecl.reporting.plots import plot_cost_reward

    values = {"A": {"total_cost": [10.0, 1000.0, float("nan")], "final_reward": [1.0, 3.0, 5.0]},
              "B": {"total_cost": [0.0], "final_reward": [2.0]}}
    ax = plot_cost_reward(values, {"A": "#ff0000"}, title="t")
    seeds_a, mean_a, seeds_b, mean_b = ax.collections
    assert len(seeds_a.get_offsets()) == 2  # the seed without a cost is left out
    assert np.allclose(mean_a.get_offsets(), [[100.0, 2.0]])  # geometric mean of the costs, mean reward
    assert seeds_b.get_offsets().tolist() == [[1.0, 2.0]]  # a zero cost drawn at 1 on the log axis
    assert ax.get_xscale() == "log"
    assert [t.get_text() for t in ax.legend().get_texts()] == ["A (n=2)", "B (n=1)"]
