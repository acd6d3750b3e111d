"""The paper's Tables I and II reproduced from the authors' published logs: every cell, the
comparison with the printed numbers, the rendered tables (metrics.published, comparison, tables)."""

from __future__ import annotations

import pytest

from safecl import metrics as M
from safecl import paper_numbers as PN
from safecl.algorithms import PAPER_AGENTS
from safecl.study import PAPER_SEQUENCE, ROBOTS, TASKS


@pytest.fixture(scope="module")
def published(published_logs):
    return M.published_metrics(published_logs, convention="paper", ddof=0)


CELLS = [
    (robot, metric, agent, task)
    for robot in ROBOTS
    for metric in PN.PAPER_METRICS
    for agent in PAPER_AGENTS
    for task in TASKS
]


def _ours(frame, robot, metric, agent, task):
    row = frame[(frame.robot == robot) & (frame.metric == metric) & (frame.agent == agent)
                & (frame.task == task)]
    assert len(row) == 1
    return float(row["mean"].iloc[0]), float(row["std"].iloc[0]), int(row["n"].iloc[0])


@pytest.mark.parametrize("robot,metric,agent,task", CELLS, ids=["-".join(c) for c in CELLS])
def test_paper_tables_reproduced(published, robot, metric, agent, task):
    mean_s, std_s = PN.PAPER_TABLES[robot][metric][agent][task]
    mean, std, n = _ours(published, robot, metric, agent, task)
    assert n == 5
    assert abs(mean - float(mean_s)) <= PN.paper_tolerance(mean_s) + 1e-9, (mean, mean_s)
    misprint = PN.KNOWN_MISPRINTS.get((robot, metric, agent, task, "std"))
    if misprint:
        printed, from_logs, _ = misprint
        assert std_s == printed == "91.8"
        assert abs(std - float(from_logs)) <= PN.paper_tolerance(from_logs) + 1e-9
        assert abs(std - float(printed)) > 5  # the logs really disagree with the print
    else:
        assert abs(std - float(std_s)) <= PN.paper_tolerance(std_s) + 1e-9, (std, std_s)


def test_compare_with_paper_all_within_print(published):
    for robot in ROBOTS:
        cmp_df = M.compare_with_paper(published, robot)
        assert len(cmp_df) == 27
        assert cmp_df.within_print.all()
        assert (cmp_df.diff_in_std.abs() < 0.02).all()
        assert cmp_df.note.astype(bool).sum() == (1 if robot == "halfcheetah" else 0)


def test_paper_tables_render(published):
    table = M.metrics_table(published, "halfcheetah")
    md = table.to_markdown()
    assert "Total Cost ↓" in md and "Forget % ↓" in md and "Final Reward ↑" in md
    assert "**17.4 ± 19.9**" in md  # Safe EWC: lowest front cost, in bold
    assert "**4,690 ± 430**" in md  # PPO+EWC: highest nominal final reward
    assert "| CPO | 787 ± 112 |" in md
    tex = table.to_latex()
    assert r"\toprule" in tex and r"\midrule" in tex and r"\bottomrule" in tex
    assert r"\textbf{17.4 $\pm$ 19.9}" in tex and r"Forget \% $\downarrow$" in tex
    page = table.to_html()
    assert page.startswith("<table") and "<strong>17.4 ±&nbsp;19.9</strong>" in page
    assert 'rowspan="3"' in page
    assert table._repr_html_() == page
    cmp = M.comparison_table(published, "halfcheetah")
    md = cmp.to_markdown()
    assert "707.1 ± 91.8†" in md and "707 ± 81.8" in md and "81.8" in md.split("†")[-1]
    assert r"\cmidrule" in cmp.to_latex()
    with pytest.raises(ValueError, match="several robots"):
        M.metrics_table(published)


def test_published_tidy_columns(published):
    assert list(published.columns) == list(M.TIDY_COLUMNS)
    assert set(published.metric) == set(M.METRICS)
    assert (published.ci_low <= published["mean"] + 1e-9).all()
    assert (published.ci_high >= published["mean"] - 1e-9).all()


def test_clean_convention_on_published_logs(published_logs):
    """The clean convention runs on SafePO logs, estimating window purity from EpLen."""
    runs = M.load_published_runs(published_logs, "halfcheetah")["ppo-ewc"]
    clean = M.task_metrics(runs[0], PAPER_SEQUENCE, 50, "clean")
    paper = M.task_metrics(runs[0], PAPER_SEQUENCE, 50, "paper")
    # the paper's front cost sums windows still full of the nominal episodes before it
    assert clean["front"]["total_cost"] < paper["front"]["total_cost"]
    assert set(clean) == {"nominal", "back", "front"}
