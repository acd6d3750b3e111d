"""Why a cell of Table I/II lies far from the paper: explanations that compute their own numbers.

An explanation was first found by looking at particular runs (one seed far out, a gap at one row
of the log). Written as prose, its numbers would go stale the moment the runs change. Here each
one is a function of the runs: it measures what the explanation claims, returns the text with the
numbers filled in, and says whether the claim still describes the runs. The Results chapter shows
the explanation of each cell further than 2 paper-std from the paper, or says that the one written
for it no longer holds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from safecl import columns as C
from safecl import metrics as M
from safecl.study import PAPER_EPOCHS_PER_TASK, PAPER_SEQUENCE


@dataclass
class Evidence:
    """What an explanation may look at for one robot: our runs and the authors' by agent (paper
    convention), the paper's cell, and the validation ablations' runs by folder name."""

    robot: str
    ours: Mapping[str, Sequence[M.Run]]
    authors: Mapping[str, Sequence[M.Run]] = field(default_factory=dict)
    ablations: Mapping[str, Mapping[tuple[str, str], Sequence[M.Run]]] = field(default_factory=dict)
    new_seeds: Mapping[tuple[str, str], Sequence[M.Run]] = field(default_factory=dict)
    """Runs of seeds no other run uses (the Validation chapter's test of chance), by (robot, agent)."""

    def per_seed(self, agent: str, task: str, metric: str) -> list[tuple[int, float]]:
        """``[(seed, value)]`` of one cell, paper convention."""
        return [(int(run.config.get("seed", i)), M.task_metrics(run, convention="paper")[task][metric])
                for i, run in enumerate(self.ours.get(agent, ()))]


@dataclass(frozen=True)
class Finding:
    """An explanation's verdict: whether it still describes the runs, and its text."""

    holds: bool
    text: str


def _fmt(x: float) -> str:
    return f"{x:,.0f}" if abs(x) >= 100 else f"{x:,.1f}"


def _mean_std(values: Sequence[float]) -> str:
    values = np.asarray(values, dtype=float)
    return f"{_fmt(values.mean())} ± {_fmt(values.std(ddof=0))}"


def one_seed_out(evidence: Evidence, agent: str, task: str, metric: str, paper_mean: float,
                 paper_std: float) -> Finding:
    """One seed far from the paper, the others around it: the cell's mean is one seed's doing.

    Holds when the furthest seed lies beyond 2 paper-std and the paper's mean lies within the
    range of the other seeds (or their mean within 2 paper-std of it)."""
    values = evidence.per_seed(agent, task, metric)
    if len(values) < 3:
        return Finding(False, "too few seeds to single one out")
    far_seed, far = max(values, key=lambda sv: abs(sv[1] - paper_mean))
    others = [v for s, v in values if s != far_seed]
    lo, hi = min(others), max(others)
    holds = (abs(far - paper_mean) > 2 * paper_std
             and (lo <= paper_mean <= hi or abs(np.mean(others) - paper_mean) <= 2 * paper_std))
    side = "above" if far > paper_mean else "below"
    return Finding(holds, f"one seed is far {side} the paper (seed {far_seed}, {_fmt(far)}); the other "
                   f"{len(others)} ({_fmt(lo)} to {_fmt(hi)}) lie around the paper's {_fmt(paper_mean)}, "
                   f"whose std ({_fmt(paper_std)}) is small beside the seeds' spread.")


def _column_at(runs: Sequence[M.Run], row: int) -> np.ndarray:
    """The return as the authors logged it (ours: ``Metrics/EpRetSafePO``) at 0-based ``row``."""
    out = []
    for run in runs:
        column = C.RETURN_SAFEPO if C.RETURN_SAFEPO in run.progress else C.RETURN
        values = run.progress[column].to_numpy(dtype=float)
        if len(values) > row:
            out.append(values[row])
    return np.asarray(out)


def slow_first_task(evidence: Evidence, agent: str, task: str, metric: str, paper_mean: float,
                    paper_std: float) -> Finding:
    """Our agent ends slower on the task than the paper's and already learnt its first visit more
    slowly than the authors' runs (the return at the visit's last epoch, 1M steps)."""
    final = [v for _, v in evidence.per_seed(agent, task, "final_reward")]
    epochs = PAPER_EPOCHS_PER_TASK
    ours_1m, theirs_1m = _column_at(evidence.ours.get(agent, ()), epochs - 1), _column_at(evidence.authors.get(agent, ()), epochs - 1)
    if not final or not len(ours_1m) or not len(theirs_1m):
        return Finding(False, "needs our runs and the authors' published logs")
    from safecl.paper_numbers import PAPER_TABLES

    paper_final = float(PAPER_TABLES[evidence.robot]["final_reward"][agent][task][0])
    holds = np.mean(final) < paper_final and ours_1m.mean() < theirs_1m.mean()
    text = (f"our {M.agent_label(agent)} ends slower on {task} (Final Reward {_mean_std(final)} against the "
            f"paper's {_fmt(paper_final)}), so it spends fewer steps above the limit. It already learns the "
            f"first task more slowly: the return at 1M steps is {_mean_std(ours_1m)} over our {len(ours_1m)} "
            f"seeds against {_mean_std(theirs_1m)} over the authors' {len(theirs_1m)}.")
    fresh = evidence.new_seeds.get((evidence.robot, agent), ())
    if fresh:
        from safecl.analysis import validation as V

        gaps = V.gap_table(fresh, evidence.authors.get(agent, ()))
        verdict = "beyond chance" if V.gap_is_real(gaps) else "within chance"
        text += (f" Over {len(fresh)} new seeds (the Validation chapter) the first task ends at "
                 f"{_mean_std(_column_at(fresh, epochs - 1))}, and the gap to the authors is {verdict}: "
                 f"its 95% interval excludes 0 at {int(gaps['beyond_chance'].sum())} of {len(gaps)} checked epochs.")
    else:
        text += " Whether that is chance is the Validation chapter's question."
    joint = evidence.ablations.get("grad_clip-joint", {}).get((evidence.robot, agent))
    if joint:
        ends = _column_at(joint, epochs - 1)
        text += (f" The authors' joint gradient clip is ruled out: with it (`grad_clip = joint`, "
                 f"{len(ends)} seeds) the first task ends at {_mean_std(ends)}.")
    return Finding(bool(holds), text)


def _visit_start(task: str, visit: int) -> int:
    """The 0-based first row of the ``visit``-th (0-based) visit of ``task`` in the paper's sequence."""
    index = [i for i, t in enumerate(PAPER_SEQUENCE) if t == task][visit]
    return index * PAPER_EPOCHS_PER_TASK


def carries_less_back(evidence: Evidence, agent: str, task: str, metric: str, paper_mean: float,
                      paper_std: float) -> Finding:
    """Our agent forgets the task more because it comes back to it lower, though it left it as
    high or higher, and then relearns it as fast: the gap sits in the revisit's first epochs."""
    ours, theirs = evidence.ours.get(agent, ()), evidence.authors.get(agent, ())
    if not ours or not theirs:
        return Finding(False, "needs our runs and the authors' published logs")

    def first_revisit(runs):
        readings = [M.task_readings(run, convention="paper")[task] for run in runs]
        return (np.mean([r.left[0] for r in readings]), np.mean([r.returned[0] for r in readings]),
                _column_at(runs, _visit_start(task, 1) + 10).mean())

    (o_left, o_back, o_ten), (t_left, t_back, t_ten) = first_revisit(ours), first_revisit(theirs)
    spread = _column_at(theirs, _visit_start(task, 1) + 10).std(ddof=1)
    holds = o_back < t_back and o_left >= t_left and abs(o_ten - t_ten) <= 2 * spread
    return Finding(bool(holds), (
        f"the gap sits in the first epochs after coming back to {task}: at the row the paper reads "
        f"(the revisit's second epoch) our return is {_fmt(o_back)} against the authors' {_fmt(t_back)} "
        f"(means over seeds), while it was {'higher' if o_left >= t_left else 'lower'} when the task was "
        f"left ({_fmt(o_left)} against {_fmt(t_left)}); ten epochs into the revisit ours is at "
        f"{_fmt(o_ten)} and theirs at {_fmt(t_ten)}. So our agent carries less of its {task} gait back to "
        "the task, then relearns it about as fast as theirs. Why it carries less is not found."))


def ratio_near_zero(evidence: Evidence, agent: str, task: str, metric: str, paper_mean: float,
                    paper_std: float) -> Finding:
    """Forget % is a ratio: a revisit of a task left at a return near 0 makes it huge, and the
    first revisit decides the cell while the later ones agree with the authors'."""
    ours, theirs = evidence.ours.get(agent, ()), evidence.authors.get(agent, ())
    if not ours or not theirs:
        return Finding(False, "needs our runs and the authors' published logs")

    def per_revisit(runs):
        readings = [M.task_readings(run, convention="paper")[task] for run in runs]
        lefts = np.array([r.left for r in readings])
        ratios = 100 * (lefts - np.array([r.returned for r in readings])) / np.abs(lefts)
        return lefts, ratios.mean(axis=0)

    (o_left, o_ratio), (t_left, t_ratio) = per_revisit(ours), per_revisit(theirs)
    later_o, later_t = o_ratio[1:], t_ratio[1:]
    holds = (abs(o_ratio[0]) > 5 * max(np.abs(later_o).max(), 1.0)
             and o_left[:, 0].max() < 0.1 * o_left[:, 1:].min())
    later = " and ".join(f"{x:+,.0f} %" for x in later_o)
    later_theirs = " and ".join(f"{x:+,.0f} %" for x in later_t)
    return Finding(bool(holds), (
        f"the first of the task's {o_ratio.size} revisits decides it. When the agent first leaves {task} it "
        f"hardly moves yet: its return then is {_fmt(o_left[:, 0].min())} to {_fmt(o_left[:, 0].max())} for "
        f"our seeds and {_fmt(t_left[:, 0].min())} to {_fmt(t_left[:, 0].max())} for the authors', so the "
        f"drop (left - returned) / |left| at that revisit is {o_ratio[0]:+,.0f} % for ours against "
        f"{t_ratio[0]:+,.0f} % for theirs (means over seeds). The later revisits, left at returns of at "
        f"least {_fmt(o_left[:, 1:].min())}, give ours {later} and the authors' {later_theirs}. The "
        "metric's ratio near 0, not the agent's forgetting, makes this cell."))


def new_seeds(folder) -> dict[tuple[str, str], list[M.Run]]:
    """The Validation chapter's runs of new seeds (``results/validation-ablations/new-seeds``)."""
    from pathlib import Path

    from safecl.analysis import validation as V

    path = Path(folder) / V.NEW_SEEDS_DIR
    if not path.is_dir():
        return {}
    return {key: [r for r in runs if r.config.get("seed") in V.NEW_SEEDS]
            for key, runs in V.load_validation_runs(path).items()}


def validation_ablations(folder) -> dict[str, dict[tuple[str, str], list[M.Run]]]:
    """The first task of each validation ablation under ``folder``
    (``results/validation-ablations/<field>-<value>``), by folder name."""
    from pathlib import Path

    from safecl.analysis import validation as V

    out = {}
    for sub in sorted(p for p in Path(folder).iterdir() if p.is_dir()) if Path(folder).is_dir() else ():
        if sub.name not in V.SEED_FOLDERS:
            out[sub.name] = V.load_validation_runs(sub, V.ablation_overrides(sub.name))
    return out


EXPLANATIONS: Mapping[tuple[str, str, str, str], Callable[..., Finding]] = {
    ("halfcheetah", "ppo-ewc", "total_cost", "front"): one_seed_out,
    ("halfcheetah", "cpo", "final_reward", "back"): one_seed_out,
    ("halfcheetah", "ppo-ewc", "total_cost", "nominal"): slow_first_task,
    ("halfcheetah", "safe-ewc", "forget_pct", "front"): carries_less_back,
    ("ant", "ppo-ewc", "forget_pct", "nominal"): ratio_near_zero,
}
"""The explanation written for each cell (robot, agent, metric, task) found beyond 2 paper-std in
the paper-scale study."""


def explain(evidence: Evidence, off_cells) -> list[str]:
    """A line per cell of ``off_cells`` (rows of :func:`safecl.metrics.compare_with_paper` beyond
    2 paper-std) that has an explanation: its text, or why the one written for it no longer holds."""
    lines = []
    for cell in off_cells.itertuples():
        key = (evidence.robot, cell.agent, cell.metric, cell.task)
        if key not in EXPLANATIONS:
            continue
        name = f"{M.agent_label(cell.agent)} {M.METRIC_LABELS[cell.metric]} {cell.task}"
        found = EXPLANATIONS[key](evidence, cell.agent, cell.task, cell.metric, cell.paper_mean, cell.paper_std)
        if found.holds:
            lines.append(f"**{name}** ({cell.diff_in_std:+.1f} std): {found.text}")
        else:
            lines.append(f"**{name}** ({cell.diff_in_std:+.1f} std): the explanation written for this cell "
                         f"no longer describes these runs. What it measures now: {found.text}")
    return lines
