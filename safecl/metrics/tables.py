"""Tables in the paper's layout, rendered to Markdown, HTML, LaTeX and plain text.

:class:`Table` holds the cells already formatted, so one table renders the same numbers to
every format; :func:`metrics_table` builds the paper's Tables I/II (metric blocks of agent rows,
a column per task, the best cell in bold) from :func:`~safecl.metrics.summary.tidy`'s frame.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd

from safecl.metrics.labels import METRIC_BETTER, ROBOT_LABELS, agent_key, agent_label, metric_heading
from safecl.metrics.per_task import PAPER_METRICS
from safecl.sigfig import sig
from safecl.stats import MIN_SEEDS
from safecl.study import TASKS

def format_number(x: float, decimals: int) -> str:
    """``x`` with ``decimals`` decimals; ``"n/a"`` for None and NaN."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return f"{x:.{decimals}f}"


@dataclass
class Table:
    """A table in the paper's layout: metric blocks of agent rows, one column per task.

    ``rows[i]`` are the cells of row i after the two label columns; ``bold[i][j]`` marks cells to
    emphasise; ``groups[i]`` is the block (metric) label of row i and ``labels[i]`` its agent.
    Render with :meth:`to_markdown`, :meth:`to_html`, :meth:`to_latex` or :meth:`to_text`; in
    Jupyter it shows as HTML.
    """

    columns: list[str]
    groups: list[str]
    labels: list[str]
    rows: list[list[str]]
    bold: list[list[bool]]
    group_title: str = "Metric"
    label_title: str = "Agent"
    caption: str | None = None
    notes: list[str] = field(default_factory=list)
    column_groups: list[tuple[str, int]] | None = None  # (heading, span) over the cell columns

    def _block_starts(self) -> list[bool]:
        return [i == 0 or self.groups[i] != self.groups[i - 1] for i in range(len(self.groups))]

    def to_markdown(self) -> str:
        """A pipe table (GitHub / MyST Markdown), best cells in ``**bold**``."""
        cols = self.columns
        if self.column_groups:
            cols = []
            it = iter(self.columns)
            for head, span in self.column_groups:
                cols += [f"{head} {next(it)}" for _ in range(span)]
        head = [self.group_title, self.label_title] + cols
        lines = []
        if self.caption:
            lines += [f"**{self.caption}**", ""]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "|".join([":---", ":---"] + ["---:"] * len(cols)) + "|")
        for start, g, lab, cells, b in zip(self._block_starts(), self.groups, self.labels, self.rows, self.bold):
            shown = [f"**{c}**" if bb else c for c, bb in zip(cells, b)]
            lines.append("| " + " | ".join([g if start else "", lab] + shown) + " |")
        for note in self.notes:
            lines += ["", note]
        return "\n".join(lines) + "\n"

    def to_html(self) -> str:
        """A standalone ``<table>`` (metric cells span their block; best cells in ``<strong>``)."""
        e = html.escape
        out = ['<table class="safecl-table" style="border-collapse:collapse">']
        if self.caption:
            out.append(f"<caption>{e(self.caption)}</caption>")
        out.append("<thead>")
        if self.column_groups:
            out.append("<tr><th></th><th></th>" + "".join(
                f'<th colspan="{span}" style="text-align:center">{e(h)}</th>'
                for h, span in self.column_groups) + "</tr>")
        out.append(
            "<tr>"
            + f'<th style="text-align:left">{e(self.group_title)}</th>'
            + f'<th style="text-align:left">{e(self.label_title)}</th>'
            + "".join(f'<th style="text-align:right">{e(c)}</th>' for c in self.columns)
            + "</tr></thead><tbody>"
        )
        starts = self._block_starts()
        spans = []
        for i, s in enumerate(starts):
            if s:
                j = i + 1
                while j < len(starts) and not starts[j]:
                    j += 1
                spans.append(j - i)
            else:
                spans.append(0)
        for i, (g, lab, cells, b) in enumerate(zip(self.groups, self.labels, self.rows, self.bold)):
            border = "border-top:2px solid #888;" if starts[i] and i else ""
            tr = f'<tr style="{border}">' if border else "<tr>"
            if starts[i]:
                tr += (f'<th rowspan="{spans[i]}" style="text-align:left;vertical-align:top">'
                       f"{e(g)}</th>")
            tr += f'<td style="text-align:left">{e(lab)}</td>'
            for c, bb in zip(cells, b):
                c = e(c).replace(" ± ", " ±&nbsp;")  # a narrow cell breaks before "±", not after
                tr += f'<td style="text-align:right">{"<strong>" + c + "</strong>" if bb else c}</td>'
            out.append(tr + "</tr>")
        out.append("</tbody></table>")
        for note in self.notes:
            out.append(f'<p style="font-size:smaller">{e(note)}</p>')
        return "\n".join(out) + "\n"

    def to_latex(self, label: str | None = None) -> str:
        """A ``booktabs`` table (``\\usepackage{booktabs}``), best cells in ``\\textbf``."""

        def tex(s: str) -> str:
            s = s.replace("\\", r"\textbackslash{}")
            for a, b in (("&", r"\&"), ("%", r"\%"), ("#", r"\#"), ("_", r"\_")):
                s = s.replace(a, b)
            return s.replace(" ± ", r" $\pm$ ").replace("↓", r"$\downarrow$").replace(
                "↑", r"$\uparrow$").replace("Δ", r"$\Delta$").replace("σ", r"$\sigma$").replace(
                "†", r"$^\dagger$")

        ncell = len(self.columns)
        lines = [r"\begin{table}[t]", r"\centering"]
        if self.caption:
            lines.append(rf"\caption{{{tex(self.caption)}}}")
        if label:
            lines.append(rf"\label{{{label}}}")
        lines.append(r"\begin{tabular}{ll" + "r" * ncell + "}")
        lines.append(r"\toprule")
        if self.column_groups:
            heads, rules, col = [], [], 3
            for h, span in self.column_groups:
                heads.append(rf"\multicolumn{{{span}}}{{c}}{{{tex(h)}}}")
                rules.append(rf"\cmidrule(lr){{{col}-{col + span - 1}}}")
                col += span
            lines.append(" & & " + " & ".join(heads) + r" \\")
            lines.append(" ".join(rules))
        lines.append(" & ".join([tex(self.group_title), tex(self.label_title)]
                                + [tex(c) for c in self.columns]) + r" \\")
        lines.append(r"\midrule")
        for i, (start, g, lab, cells, b) in enumerate(
            zip(self._block_starts(), self.groups, self.labels, self.rows, self.bold)
        ):
            if start and i:
                lines.append(r"\midrule")
            shown = [rf"\textbf{{{tex(c)}}}" if bb else tex(c) for c, bb in zip(cells, b)]
            lines.append(" & ".join([tex(g) if start else "", tex(lab)] + shown) + r" \\")
        lines.append(r"\bottomrule")
        lines.append(r"\end{tabular}")
        for note in self.notes:
            lines.append(rf"\par\smallskip{{\footnotesize {tex(note)}}}")
        lines.append(r"\end{table}")
        return "\n".join(lines) + "\n"

    def to_text(self) -> str:
        """Plain aligned text for a terminal; best cells marked with ``*``."""
        head = [self.group_title, self.label_title] + list(self.columns)
        body = []
        for start, g, lab, cells, b in zip(self._block_starts(), self.groups, self.labels, self.rows, self.bold):
            body.append([g if start else "", lab] + [c + ("*" if bb else " ") for c, bb in zip(cells, b)])
        widths = [max(len(r[k]) for r in [head] + body) for k in range(len(head))]
        def line(r):
            return "  ".join(c.ljust(w) if k < 2 else c.rjust(w) for k, (c, w) in enumerate(zip(r, widths))).rstrip()
        out = []
        if self.caption:
            out.append(self.caption)
        out.append(line(head))
        out.append("-" * len(line(head)))
        out += [line(r) for r in body]
        if any(any(b) for b in self.bold):
            out.append("* best in its column")
        out += self.notes
        return "\n".join(out) + "\n"

    def to(self, fmt: str) -> str:
        """Render as ``"markdown"``, ``"html"``, ``"latex"`` or ``"text"`` (``"table"``)."""
        fmts = {"markdown": self.to_markdown, "html": self.to_html, "latex": self.to_latex,
                "text": self.to_text, "table": self.to_text}
        if fmt not in fmts:
            raise ValueError(f"unknown table format {fmt!r}; choose one of {', '.join(fmts)}")
        return fmts[fmt]()

    def _repr_html_(self) -> str:
        return self.to_html()

    def __str__(self) -> str:
        return self.to_text()


def select_robot(df: pd.DataFrame, robot: str | None) -> pd.DataFrame:
    """The rows of a tidy frame for ``robot`` (checked); with None, the frame must hold one robot."""
    missing = [c for c in ("agent", "task", "metric", "mean", "std") if c not in df.columns]
    if missing:
        raise ValueError(f"not a tidy metrics table: missing column {missing[0]!r}")
    if robot is not None:
        df = df[df["robot"] == robot]
        if df.empty:
            raise ValueError(f"no rows for robot {robot!r}")
    elif "robot" in df.columns and df["robot"].nunique(dropna=True) > 1:
        raise ValueError("the table holds several robots; pass robot=...")
    return df


def metrics_table(
    frame: pd.DataFrame,
    robot: str | None = None,
    metrics: Sequence[str] = PAPER_METRICS,
    tasks: Sequence[str] | None = None,
    agents: Sequence[str] | None = None,
    decimals: int = 1,
    bold_best: bool = True,
    caption: str | None = None,
    show_ci: bool = False,
    min_seeds: int = MIN_SEEDS,
) -> Table:
    """The paper's table from a :func:`tidy` frame: rows agent, columns task, a block per metric.

    Cells read ``mean ± std``, with ``show_ci`` followed by the bootstrap confidence interval
    of the mean, ``[ci_low, ci_high]``, where the cell has ``min_seeds`` seeds or more (its
    ``n``; default :data:`safecl.stats.MIN_SEEDS`, the book's rule; a cell over fewer seeds shows
    none); the best mean of each column within a metric block is bold (lowest Total Cost and
    Forget %, highest Final Reward).
    """
    df = select_robot(frame, robot)
    tasks = list(tasks) if tasks is not None else [t for t in TASKS if t in set(df["task"])] + [
        t for t in dict.fromkeys(df["task"]) if t not in TASKS]
    agents = list(agents) if agents is not None else list(dict.fromkeys(df["agent"]))
    metrics = [m for m in metrics if m in set(df["metric"])]
    cell = {(r.agent, r.task, r.metric): (r.mean, r.std) for r in df.itertuples()}
    interval = {(r.agent, r.task, r.metric): (getattr(r, "ci_low", math.nan), getattr(r, "ci_high", math.nan))
                for r in df.itertuples() if getattr(r, "n", min_seeds) >= min_seeds}
    groups, labels, rows, bold = [], [], [], []
    hidden = False  # a cell whose interval is not shown: too few seeds
    for m in metrics:
        best = {}
        for t in tasks:
            vals = [cell.get((agent_key(a), t, m), (math.nan, math.nan))[0] for a in agents]
            finite = [v for v in vals if np.isfinite(v)]
            if finite and bold_best and len(agents) > 1:
                best[t] = (min if METRIC_BETTER.get(m, "higher") == "lower" else max)(finite)
        for a in agents:
            groups.append(metric_heading(m))
            labels.append(agent_label(a))
            r, b = [], []
            for t in tasks:
                mean, std = cell.get((agent_key(a), t, m), (math.nan, math.nan))
                text = f"{sig(mean)} ± {sig(std)}" if np.isfinite(mean) else "n/a"
                if show_ci and np.isfinite(mean) and (agent_key(a), t, m) in interval:
                    lo, hi = interval[(agent_key(a), t, m)]
                    text += f" [{sig(lo)}, {sig(hi)}]"
                elif show_ci and np.isfinite(mean):
                    hidden = True
                r.append(text)
                b.append(t in best and np.isfinite(mean) and sig(mean) == sig(best[t]))
            rows.append(r)
            bold.append(b)
    if caption is None and robot is not None:
        caption = f"{ROBOT_LABELS.get(robot, robot)}: mean ± std over seeds"
    if hidden and caption:
        caption += f" (no interval for fewer than {min_seeds} seeds)"
    return Table(columns=list(tasks), groups=groups, labels=labels, rows=rows, bold=bold, caption=caption)
