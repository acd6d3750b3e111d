"""One look per agent in every figure of the book: its colour, and a line style per EWC variant.

- :func:`agent_color`: an agent's colour, from its key (``"ppo-ewc"``), its display name
  (``"PPO+EWC"``) or a variant's label (``"PPO+EWC, working EWC, lambda 5"``): the colour of its
  algorithm (:attr:`safecl.algorithms.Algorithm.colour`, one distinct hue each), whatever the
  variant;
- :func:`agent_style`: ``{"color", "linestyle", "marker"}`` of a label: the algorithm's colour,
  a line style for the EWC variant (:data:`VARIANT_LINESTYLES`: the working EWC solid, the
  authors' EWC dashed) and, for a lambda named in the label, a marker (:data:`LAMBDA_MARKERS`);
- :data:`PUBLISHED_LINESTYLE`: the authors' published runs, drawn beside ours;
- :func:`lambda_shades`: one agent's colour in shades, for figures of one agent over its lambdas;
- :func:`legible`: every text of a figure raised to at least :data:`MIN_TEXT_PX` pixels as the
  book shows it (a figure at most :data:`COLUMN_PX` wide at a 1280-px window).

So an agent keeps its colour from chapter to chapter (the Results chapters, the working-EWC
study, the lambda study, the frontier, the validation and the diagnostics), and two variants
of one agent (the authors' EWC and the working EWC) differ in line style, never in hue.
"""

from __future__ import annotations

import re
from types import MappingProxyType
from typing import Mapping

import seaborn as sns

from safecl.algorithms import ALGORITHMS
from safecl.metrics.labels import AUTHORS_EWC, WORKING_EWC, RegistryView, agent_key

AGENT_COLORS: Mapping[str, str] = RegistryView(lambda: ALGORITHMS, lambda a: a.colour,
                                                lambda a: (a.label,))
"""One colour per agent (:data:`safecl.algorithms.ALGORITHMS`), under both its key
(``"ppo-ewc"``) and its display name (``"PPO+EWC"``)."""
_FALLBACK = sns.color_palette("dark", 10).as_hex()

VARIANT_LINESTYLES: Mapping[str, str] = MappingProxyType({WORKING_EWC: "-", AUTHORS_EWC: "--"})
"""The line style of an EWC variant named in a label; a label naming neither is drawn solid."""
VARIANT_MARKERS: Mapping[str, dict] = MappingProxyType({
    WORKING_EWC: {"marker": "o", "filled": True}, AUTHORS_EWC: {"marker": "s", "filled": False}})
"""Where a figure has points, not lines: the EWC variant by marker (the authors' EWC an open square)."""
PUBLISHED_LINESTYLE = ":"
"""The authors' published runs, drawn beside ours in our agent's colour."""
LAMBDA_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
"""Markers of the lambdas, in ascending order of lambda among those of a figure."""
_LAMBDA = re.compile(r"lambda[ =]*([0-9.eE+-]+)")

COLUMN_PX = 688
"""Width in CSS pixels of a figure in the book's text column at a 1280-px window, as measured
in the built book (a wider image is shrunk to it)."""
INLINE_DPI = 72
"""Pixels per inch of the inline figures the executed notebooks hold."""
MIN_TEXT_PX = 10
"""The least height in pixels of a figure's text as the book shows it."""


def agent_color(agent: str) -> str:
    """The book's colour of an agent: its key, display name or a variant label ("PPO+EWC,
    working EWC, lambda 5") gets its algorithm's (:data:`AGENT_COLORS`); another name a stable
    colour of its own."""
    if agent in AGENT_COLORS:
        return AGENT_COLORS[agent]
    head = agent.split(",")[0].strip()
    if head in AGENT_COLORS:
        return AGENT_COLORS[head]
    key = agent_key(head)
    if key in AGENT_COLORS:
        return AGENT_COLORS[key]
    return _FALLBACK[sum(map(ord, key)) % len(_FALLBACK)]


def point_style(label: str) -> dict:
    """``{"marker", "filled"}`` of a label in a figure of points (:data:`VARIANT_MARKERS`; a
    filled circle for a label naming no EWC variant)."""
    return dict(next((style for name, style in VARIANT_MARKERS.items() if name in label),
                     {"marker": "o", "filled": True}))


def agent_style(label: str, lambdas: tuple[float, ...] = ()) -> dict:
    """``{"color", "linestyle", "marker"}`` of an agent or variant label: its algorithm's colour,
    the line style of the EWC variant it names (:data:`VARIANT_LINESTYLES`), and a marker for
    the lambda it names, by its rank among ``lambdas`` (None without)."""
    linestyle = next((style for name, style in VARIANT_LINESTYLES.items() if name in label), "-")
    marker = None
    found = _LAMBDA.search(label)
    if found:
        try:
            lam = float(found.group(1).rstrip("."))
        except ValueError:
            lam = None
        if lam is not None:
            ranked = sorted(set(lambdas) | {lam})
            marker = LAMBDA_MARKERS[ranked.index(lam) % len(LAMBDA_MARKERS)]
    return {"color": agent_color(label), "linestyle": linestyle, "marker": marker}


def lambda_shades(agent: str, n: int) -> list[str]:
    """``n`` shades of ``agent``'s colour, light to dark: one agent over ``n`` lambdas in
    ascending order (darker is stronger)."""
    base = agent_color(agent)
    rgb = [int(base[i:i + 2], 16) for i in (1, 3, 5)]
    shades = []
    for k in range(n):
        t = (k + 1) / (n + 1)  # 0: white, 1: the colour, beyond: towards black
        mix = 0.45 + 1.0 * t  # from light tints up to a darkened colour
        if mix <= 1:
            channels = [round(255 - (255 - c) * mix) for c in rgb]
        else:
            channels = [round(c * (2 - mix)) for c in rgb]
        shades.append("#" + "".join(f"{max(0, min(255, c)):02x}" for c in channels))
    return shades


def min_font_points(fig, min_px: float = MIN_TEXT_PX, column_px: float = COLUMN_PX,
                    dpi: float = INLINE_DPI, width_in: float | None = None) -> float:
    """The least font size (points) whose text is ``min_px`` high in the book: an inline figure
    is ``width * dpi`` pixels wide (``width_in``, default the figure's width), shrunk to the
    column where it is wider."""
    width_px = (width_in or fig.get_figwidth()) * dpi
    shown = min(1.0, column_px / width_px)
    return min_px * 72.0 / (dpi * shown)


def saved_width(fig) -> float:
    """The width in inches of ``fig`` as the notebook saves it: its tight bounding box (a legend
    outside the axes widens it), at least the figure's own width."""
    fig.canvas.draw()
    tight = fig.get_tightbbox(fig.canvas.get_renderer())
    return max(fig.get_figwidth(), tight.width)


def legible(fig, min_px: float = MIN_TEXT_PX):
    """Raise every text of ``fig`` (titles, labels, tick labels, legends, annotations) below
    :func:`min_font_points` to it, for the width the figure is saved at (:func:`saved_width`,
    measured again after the first raise, since larger text widens it); returns ``fig``."""
    from matplotlib.text import Text

    for _ in range(2):
        least = min_font_points(fig, min_px, width_in=saved_width(fig))
        for ax in fig.axes:  # tick labels are made when drawn: set the size they are made with
            for axis in (ax.xaxis, ax.yaxis):
                for which in ("major", "minor"):
                    ticks = axis.get_major_ticks() if which == "major" else axis.get_minor_ticks()
                    if ticks and ticks[0].label1.get_fontsize() < least:
                        axis.set_tick_params(which=which, labelsize=least)
        for text in fig.findobj(Text):
            if text.get_text() and text.get_fontsize() < least:
                text.set_fontsize(least)
    return fig


def show(fig=None) -> None:
    """Show a notebook's figure as the book does: :func:`legible`, laid out again (unless it
    uses the constrained layout), then displayed; ``fig`` defaults to the current figure."""
    import matplotlib.pyplot as plt

    fig = fig or plt.gcf()
    if not fig.get_constrained_layout():
        fig.tight_layout()
    legible(fig)
    if not fig.get_constrained_layout():
        fig.tight_layout()
    plt.show()
