"""Tests of safecl.reporting.palette: one colour per agent in every figure, a line style per EWC
variant, and text that the book shows at least 10 px high."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from safecl.algorithms import ALGORITHMS  # noqa: E402
from safecl.reporting import palette  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def test_a_variant_label_takes_its_algorithms_colour_and_its_variants_line_style():
    orange = ALGORITHMS["ppo-ewc"].colour
    for label in ("ppo-ewc", "PPO+EWC", "PPO+EWC, working EWC", "PPO+EWC, authors' EWC",
                  "PPO+EWC, working EWC, lambda 5"):
        assert palette.agent_color(label) == orange
    assert palette.agent_style("PPO+EWC, working EWC")["linestyle"] == "-"
    assert palette.agent_style("PPO+EWC, authors' EWC")["linestyle"] == "--"
    assert palette.agent_style("CPO")["linestyle"] == "-" and palette.agent_style("CPO")["marker"] is None
    # lambdas: a marker each, by rank among those of the figure
    markers = [palette.agent_style(f"PPO+EWC, working EWC, lambda {lam:g}", (1.0, 5.0, 10.0))["marker"]
               for lam in (1.0, 5.0, 10.0)]
    assert len(set(markers)) == 3


def test_the_agents_drawn_together_have_hues_far_apart():
    """PPO, PPO+EWC and PPO-Lag+EWC share the std and KL figures (they were three oranges)."""
    def rgb(colour):
        return [int(colour[i:i + 2], 16) for i in (1, 3, 5)]
    together = ("ppo", "ppo-ewc", "ppo-lag", "ppo-lag-ewc", "cpo", "safe-ewc")
    for i, a in enumerate(together):
        for b in together[i + 1:]:
            distance = sum((x - y) ** 2 for x, y in zip(rgb(ALGORITHMS[a].colour), rgb(ALGORITHMS[b].colour))) ** 0.5
            assert distance > 70, (a, b)


def test_lambda_shades_are_one_hue_light_to_dark():
    shades = palette.lambda_shades("ppo-ewc", 6)
    assert len(set(shades)) == 6
    brightness = [sum(int(s[i:i + 2], 16) for i in (1, 3, 5)) for s in shades]
    assert brightness == sorted(brightness, reverse=True)


def test_legible_raises_every_text_to_ten_pixels_as_the_book_shows_it():
    # 9 in at 72 dpi is 648 px, within the 688-px column: 10 px is 10 points
    fig, ax = plt.subplots(figsize=(9, 3))
    ax.plot([0, 1], [0, 1], label="a line")
    ax.set_title("title", fontsize=6)
    ax.tick_params(labelsize=5)
    ax.legend(fontsize=6)
    ax.annotate("note", (0.5, 0.5), fontsize=4)
    palette.legible(fig)
    fig.canvas.draw()
    sizes = [t.get_fontsize() for t in fig.findobj(matplotlib.text.Text) if t.get_text()]
    assert min(sizes) >= 10 - 1e-9
    # a 20-in figure is shrunk to the column (1440 px -> 688): it needs 10 * 1440 / 688 points
    wide = plt.figure(figsize=(20, 3))
    assert palette.min_font_points(wide) == pytest.approx(10 * 1440 / 688)
    # a legend outside the axes widens the saved figure, and so the text it needs
    fig, ax = plt.subplots(figsize=(9, 3))
    ax.plot([0, 1], [0, 1], label="a rather long legend entry that sticks out")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    assert palette.saved_width(fig) > 9
    palette.legible(fig)
    needed = palette.min_font_points(fig, width_in=palette.saved_width(fig))
    assert needed > 10
    assert min(t.get_fontsize() for t in fig.findobj(matplotlib.text.Text) if t.get_text()) >= 0.95 * needed
    # text already larger is left as it is
    fig, ax = plt.subplots(figsize=(10, 3))
    ax.set_title("big", fontsize=16)
    palette.legible(fig)
    assert ax.title.get_fontsize() == 16


def test_in_a_figure_of_points_the_authors_ewc_is_an_open_square():
    from safecl.reporting import plots

    assert palette.point_style("PPO+EWC, authors' EWC") == {"marker": "s", "filled": False}
    assert palette.point_style("PPO+EWC, working EWC") == {"marker": "o", "filled": True}
    fig, ax = plt.subplots()
    values = {"total_cost": [10.0, 20.0, 30.0], "final_reward": [1.0, 2.0, 3.0]}
    plots.plot_cost_reward({"PPO+EWC, authors' EWC": values, "PPO+EWC, working EWC": values}, {}, ax=ax)
    means = ax.collections[1::2]  # seeds, mean, seeds, mean
    assert [len(c.get_facecolors()) and c.get_facecolors()[0][3] for c in means] == [0.0, 1.0]
    assert {tuple(c.get_edgecolors()[0][:3]) for c in means[:1]} == {
        tuple(int(ALGORITHMS["ppo-ewc"].colour[i:i + 2], 16) / 255 for i in (1, 3, 5))}


def test_agent_colors_read_only_and_complete():
    for key in ("cpo", "ppo-ewc", "safe-ewc", "ppo", "ppo-lag", "ppo-lag-ewc", "cpo-ewc", "trpo",
                "CPO", "PPO+EWC", "Safe EWC", "PPO-Lag", "PPO-Lag+EWC", "CPO+EWC"):
        assert key in palette.AGENT_COLORS
    assert palette.AGENT_COLORS["PPO+EWC"] == palette.AGENT_COLORS["ppo-ewc"]
    colours = [a.colour for a in ALGORITHMS.values()]
    assert len(set(colours)) == len(colours)
    with pytest.raises(TypeError):
        palette.AGENT_COLORS["cpo"] = "#000000"
    assert palette.agent_color("ppo_ewc") == palette.AGENT_COLORS["ppo-ewc"]
    # An agent the book does not know gets a palette colour that does not depend on the process
    # (not on Python's salted str hash): the same in a fresh interpreter with another hash seed.
    fallback = palette.agent_color("my-new-agent")
    assert fallback in palette._FALLBACK
    code = "from safecl.reporting import palette; print(palette.agent_color('my-new-agent'))"
    env = {**os.environ, "PYTHONHASHSEED": "12345", "MPLBACKEND": "Agg"}
    fresh = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                           cwd=Path(__file__).resolve().parents[2], timeout=120,
                           check=True).stdout.strip()
    assert fresh == fallback
