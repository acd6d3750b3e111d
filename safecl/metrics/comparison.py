"""This reproduction next to the paper's printed Tables I and II.

The paper prints one decimal; a reproduced cell "agrees" when it lies within 0.6 of the last
printed digit (:func:`safecl.paper_numbers.paper_tolerance`), and the one known misprint is
compared with what the authors' logs give and marked in the rendered table.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from safecl import paper_numbers as _paper
from safecl.algorithms import PAPER_AGENTS
from safecl.metrics.labels import ROBOT_LABELS, agent_label, metric_heading
from safecl.metrics.tables import Table, format_number, select_robot
from safecl.sigfig import sig
from safecl.study import TASKS

def compare_with_paper(frame: pd.DataFrame, robot: str, reference: str = "printed") -> pd.DataFrame:
    """This reproduction next to the paper's printed numbers, one row per cell of Table I/II.

    Columns: robot, agent, task, metric, paper_mean, paper_std (as printed), paper_std_logs (the
    std the authors' logs give; differs only at the known misprint), mean, std (ours),
    diff = mean - paper_mean, diff_in_std = diff / paper_std (how many of the paper's standard
    deviations apart), within_print (both mean and std within 0.6 of the last printed digit,
    the std compared with what the logs give), note.
    """
    df = select_robot(frame, robot)
    cell = {(r.agent, r.task, r.metric): (r.mean, r.std) for r in df.itertuples()}
    rows = []
    table = _paper.PAPER_TABLES[robot]
    for metric in _paper.PAPER_METRICS:
        for agent in PAPER_AGENTS:
            for task in TASKS:
                pm_s, ps_s = table[metric][agent][task]
                mis = _paper.KNOWN_MISPRINTS.get((robot, metric, agent, task, "std"))
                ps_logs_s = mis[1] if mis else ps_s
                mean, std = cell.get((agent, task, metric), (math.nan, math.nan))
                pm, ps, ps_logs = float(pm_s), float(ps_s), float(ps_logs_s)
                diff = mean - pm
                ok = (abs(diff) <= _paper.paper_tolerance(pm_s) + 1e-9
                      and abs(std - ps_logs) <= _paper.paper_tolerance(ps_logs_s) + 1e-9)
                rows.append({
                    "robot": robot, "agent": agent, "task": task, "metric": metric,
                    "paper_mean": pm, "paper_std": ps, "paper_std_logs": ps_logs,
                    "paper_mean_printed": pm_s, "paper_std_printed": ps_s,
                    "mean": mean, "std": std, "diff": diff,
                    "diff_in_std": diff / ps if ps else math.nan,
                    "within_print": bool(ok),
                    "note": mis[2] if mis else "",
                })
    return pd.DataFrame(rows)


def comparison_table(frame: pd.DataFrame, robot: str, decimals: int = 1) -> Table:
    """Side-by-side table "paper vs this reproduction": per task, paper, ours and Δ/σ.

    Δ/σ = (our mean - paper mean) / paper std. The paper's cells are shown as printed; the
    misprinted one is marked † with a note.
    """
    cmp_df = compare_with_paper(frame, robot)
    cols, groups_h = [], []
    for t in TASKS:
        groups_h.append((t, 3))
        cols += ["paper", "ours", "Δ/σ"]
    groups, labels, rows, bold, notes = [], [], [], [], []
    for metric in _paper.PAPER_METRICS:
        for agent in PAPER_AGENTS:
            groups.append(metric_heading(metric))
            labels.append(agent_label(agent))
            r = []
            for t in TASKS:
                row = cmp_df[(cmp_df.metric == metric) & (cmp_df.agent == agent) & (cmp_df.task == t)].iloc[0]
                mark = "†" if row.note else ""
                if row.note and row.note not in notes:
                    notes.append("† " + row.note)
                r += [
                    f"{row.paper_mean_printed} ± {row.paper_std_printed}{mark}",
                    f"{sig(row['mean'])} ± {sig(row['std'])}" if np.isfinite(row["mean"]) else "n/a",
                    f"{row.diff_in_std:+.2f}" if np.isfinite(row.diff_in_std) else "n/a",
                ]
            rows.append(r)
            bold.append([False] * len(r))
    caption = f"{ROBOT_LABELS.get(robot, robot)}: the paper's table vs this reproduction"
    return Table(columns=cols, groups=groups, labels=labels, rows=rows, bold=bold, caption=caption,
                 notes=notes, column_groups=groups_h)
