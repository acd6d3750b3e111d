"""What the chapter "The study with an EWC that trains" concludes from its runs.

The runs and rows are :mod:`safecl.studies.working_ewc`; this module compares them:

- :func:`questions`, the questions the paper could not answer, as claims judged like the
  paper's findings (:mod:`safecl.analysis.findings`);
- :func:`cell_differences`, two agents compared cell by cell (metric x task) with bootstrap
  intervals, and the whole table tested at once (:func:`safecl.stats.max_t_test`): how the
  control (PPO against the authors' PPO+EWC, predicted the same) and the working EWC's effect are
  measured;
- the ``*_in_words`` functions, those results as the sentences of the chapter's summary, so that
  every number in its prose is computed when the book is built.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from safecl import columns as C
from safecl import metrics as M
from safecl import stats as S
from safecl.analysis.findings import interval_text, judge, less
from safecl.studies.working_ewc import AUTHORS_EWC, WORKING_EWC
from safecl.study import TASKS


def questions():
    """The questions the paper could not answer, as claims on the chapter's rows
    (:class:`safecl.analysis.findings.Claim`; a claim holds when its statistic is below 0):
    does a working EWC forget less than PPO (in Forget % and in return units), what does it cost
    in final reward, and does Safe EWC's safety come from the reward shaping alone (the authors'
    Safe EWC, PPO on r - beta c, against PPO; the working EWC against the shaping)."""
    ppo_ewc, safe, live_safe = f"PPO+EWC, {WORKING_EWC}", f"Safe EWC, {WORKING_EWC}", f"Safe EWC, {AUTHORS_EWC}"
    return (
        ("Does a working EWC forget less than PPO?", less("forget_pct", ppo_ewc, "PPO")),
        ("Does it forget less than PPO in return units?", less("forget", ppo_ewc, "PPO")),
        ("Does it cost final reward against PPO?", less("final_reward", ppo_ewc, "PPO")),
        ("Is Safe EWC with the authors' EWC (PPO on r - beta c) safer than PPO?",
         less("total_cost", live_safe, "PPO")),
        ("Does the working EWC make Safe EWC safer than the reward shaping alone?",
         less("total_cost", safe, live_safe)),
    )


def judge_questions(values) -> pd.DataFrame:
    """Each question's claim judged on ``values`` (:func:`safecl.analysis.findings.seed_values`
    of the rows), one row per question; ``note`` says where its Forget % divided by a return
    near 0, with the return-unit measurement (:func:`safecl.analysis.findings.near_zero_note`)."""
    rows = []
    for question, claim in questions():
        verdict = judge(claim, values)
        rows.append({"question": question, "claim": claim.text(), "statistic": verdict["statistic"],
                     "95% CI": interval_text(verdict),
                     "verdict": verdict["verdict"], "note": verdict["note"]})
    return pd.DataFrame(rows)


COMPARED_METRICS: tuple[str, ...] = (*M.PAPER_METRICS, "forget")
"""What the chapter compares agents on: the paper's three metrics, and the forgetting in return
units, which stays readable where Forget % does not (a task left near zero return)."""


def cell_differences(a: Sequence[M.Run], b: Sequence[M.Run], convention: str = "paper",
                     reps: int = 10_000, seed: int = 0,
                     metrics: Sequence[str] = COMPARED_METRICS) -> pd.DataFrame:
    """Per (metric, task): mean of ``a`` minus mean of ``b`` over their seeds, with a 95%
    percentile bootstrap interval (each side's seeds resampled independently); ``same`` when the
    interval holds 0, i.e. the two agents cannot be told apart on that cell
    (:func:`mean_difference`). Column ``p (max-T)`` is each cell's p-value adjusted for the whole
    table (:func:`safecl.stats.max_t_test` over the runs' cells), so that the
    table can be read as one test of "the two agents are the same"; ``attrs["permutation"]``
    holds the test's result."""
    cells = [(metric, task) for metric in metrics for task in TASKS]

    def matrix(runs: Sequence[M.Run]) -> np.ndarray:  # (runs, cells), NaN where a run has no value
        per_run = [M.task_metrics(run, convention=convention) for run in runs]
        return np.array([[m.get(task, {}).get(metric, np.nan) for metric, task in cells] for m in per_run],
                        dtype=float).reshape(len(per_run), len(cells))

    runs_a, runs_b = matrix(a), matrix(b)
    rng = S.generator(seed)  # one stream, drawn cell after cell
    rows, kept = [], []
    for j, (metric, task) in enumerate(cells):
        x, y = runs_a[:, j], runs_b[:, j]
        x, y = x[np.isfinite(x)], y[np.isfinite(y)]
        if not len(x) or not len(y):
            continue
        difference, low, high, same = mean_difference(x, y, rng, reps)
        rows.append({"metric": M.METRIC_LABELS[metric], "task": task, "difference": difference,
                     "ci_low": low, "ci_high": high, "same": same, "seeds": f"{len(x)}/{len(y)}"})
        kept.append(j)
    table = pd.DataFrame(rows)
    if kept:
        tested = S.max_t_test(runs_a[:, kept], runs_b[:, kept], seed=seed)
        table["p (max-T)"] = tested.adjusted
        table.attrs["permutation"] = tested
    return table


def mean_difference(x: np.ndarray, y: np.ndarray, rng: np.random.Generator,
                    reps: int = 10_000) -> tuple[float, float, float, bool]:
    """``mean(x) - mean(y)``, its 95% percentile bootstrap interval (each side resampled on its
    own, x's draws then y's, from ``rng`` where it stands: :func:`safecl.stats.difference_interval`)
    and whether the interval holds 0 (the two cannot be told apart). With fewer than two
    values on a side there is no interval (NaN, nothing drawn), and nothing can be told apart.

    Two seeds a side do get an interval here, below :data:`safecl.stats.MIN_SEEDS` (a test holds
    it); :func:`cell_differences` reports each cell's seeds beside it."""
    difference = float(np.mean(x) - np.mean(y))
    if len(x) < 2 or len(y) < 2:
        return difference, float("nan"), float("nan"), True
    low, high = S.difference_interval(x, y, reps=reps, seed=rng, min_seeds=2)
    return difference, low, high, bool(low <= 0 <= high)


def first_epochs_agree(a: Sequence[M.Run], b: Sequence[M.Run]) -> tuple[int, int]:
    """Of the seeds both ``a`` and ``b`` ran, in how many the two runs log the same return in
    their first epoch: (agreeing, shared seeds). That epoch's episodes are collected before any
    update, from the same weights and environment seeds, so a difference there is float rounding
    in the simulation and the acting (which is not the same on every CPU), not the algorithm.
    Seeds whose first epoch finished no episode (a NaN return) are left out."""
    first = {}
    for runs, side in ((a, 0), (b, 1)):
        for run in runs:
            if len(run.progress):
                first.setdefault(run.config.get("seed"), [None, None])[side] = float(run.progress[C.RETURN].iloc[0])
    shared = [pair for pair in first.values() if None not in pair and np.isfinite(pair).all()]
    return sum(x == y for x, y in shared), len(shared)


def differences_in_words(cells: pd.DataFrame) -> str:
    """:func:`cell_differences` as one clause per metric: the tasks on which the first agent is
    higher, and lower, than the second (the cells whose interval excludes 0), each with the
    difference of the means; the cells that cannot be told apart are not named."""
    clauses = []
    for metric, group in cells.groupby("metric", sort=False):
        told = group[~group["same"]]
        sides = []
        for word, side in (("higher", told[told["difference"] > 0]), ("lower", told[told["difference"] < 0])):
            if len(side):
                sides.append(f"{word} on " + ", ".join(f"{r.task} ({r.difference:+.0f})" for r in side.itertuples()))
        clauses.append(f"{metric} " + (" and ".join(sides) if sides else "not told apart on any task"))
    return "; ".join(clauses)


def control_in_words(cells: pd.DataFrame) -> str:
    """:func:`cell_differences` of the authors' PPO+EWC against PPO (the control, predicted the
    same) in words: the seeds, how many cells cannot be told apart, and the others."""
    live, ppo = cells["seeds"].iloc[0].split("/")
    words = (f"{live} seeds of the authors' PPO+EWC, {ppo} of PPO; {int(cells['same'].sum())} of "
             f"{len(cells)} cells cannot be told apart; the authors' PPO+EWC minus PPO where the 95% "
             f"interval excludes 0: {differences_in_words(cells)}")
    tested = cells.attrs.get("permutation")
    return words if tested is None else f"{words}; {family_in_words(tested, cells)}"


def family_in_words(tested, cells: pd.DataFrame) -> str:
    """The max-T permutation test of a :func:`cell_differences` table in words: a 95% interval
    excludes 0 by chance in about one cell in twenty, so the table is read as one test."""
    if not np.isfinite(tested.p_value):
        return "no cell has a value in every run, so the table cannot be tested as a whole"
    used = int(np.isfinite(cells["p (max-T)"]).sum())
    splits = f"all {tested.splits}" if tested.exact else f"{tested.splits - 1} random"
    told = int((cells["p (max-T)"] < 0.05).sum())
    verdict = ("the runs are consistent with one agent" if tested.p_value >= 0.05 else
               f"they differ, on {told} cell{'s' * (told != 1)} after the adjustment")
    return (f"as one test of the whole table (by chance a 95% interval excludes 0 in about one cell "
            f"in twenty), the largest standardised difference over its {used} cells, against {splits} "
            f"splits of the runs in two, gives p = {tested.p_value:.2f}: {verdict}")


def seed_counts(cells: pd.DataFrame) -> str:
    """The seeds behind :func:`cell_differences` of working against authors' EWC, in words."""
    working, authors = cells["seeds"].iloc[0].split("/")
    return f"{working} seed{'s' * (working != '1')} with the working EWC, {authors} with the authors'"


def plasticity_in_words(table: pd.DataFrame, agent: str, max_passes: int) -> str | None:
    """The :func:`safecl.metrics.plasticity_table` rows of ``agent`` with the working EWC and with
    the authors' in one sentence: the policy std at the first anchor and at the end, the update KL
    and PPO's passes after the first task; None unless both rows are there."""
    by = table.set_index("agent")
    working, authors = f"{agent}, {WORKING_EWC}", f"{agent}, {AUTHORS_EWC}"
    if working not in by.index or authors not in by.index:
        return None
    w, a = by.loc[working], by.loc[authors]
    return (f"with the working EWC, {agent}'s policy std is {w.std_first_anchor:.2f} when the first anchor "
            f"is set and {w.std_end:.2f} at the end (with the authors' EWC {a.std_first_anchor:.2f} and "
            f"{a.std_end:.2f}); after its first task an update moves the policy by a mean KL of "
            f"{w.kl_after:.4f} (authors' {a.kl_after:.4f}), and PPO makes {w.passes_after:.1f} of its "
            f"at most {max_passes} passes an epoch (authors' {a.passes_after:.1f}): the KL early stop "
            f"{'seldom' if w.passes_after > 0.9 * max_passes else 'still'} ends them")


def reach_in_words(table: pd.DataFrame, agent: str, lambdas: Sequence[float], lambda_star: float,
                   tasks: int) -> str | None:
    """What the penalty forbids the log-std (:func:`safecl.metrics.log_std_reach`), in one sentence:
    the move of the log-std of ``agent`` with the authors' EWC after its first task (the log of its
    mean std's ratio, a :func:`safecl.metrics.plasticity_table` row), the largest lambda that still
    allows it with one anchor, and the reach at lambda* with one anchor and with ``tasks``; None
    without the authors' row or where its std did not shrink."""
    by = table.set_index("agent")
    authors = f"{agent}, {AUTHORS_EWC}"
    if authors not in by.index:
        return None
    move = float(M.log_std_move(by.loc[[authors]]).iloc[0])
    if not move > 0:
        return None
    largest = M.strength_for_reach(move)
    allowed = [lam for lam in lambdas if lam <= largest]
    where = ("no lambda of the grid allows it" if not allowed else
             f"of the grid, only lambda = {', '.join(f'{lam:g}' for lam in allowed)} allow{'s' if len(allowed) == 1 else ''} it")
    return (f"the authors' {agent} moves its log-std by {move:.2f} after its first task (the log of its "
            f"mean std's ratio); a working penalty forbids that move at any lambda above "
            f"{largest:.2f} ({where}): at lambda* = {lambda_star:g} the log-std cannot settle further than "
            f"{M.log_std_reach(lambda_star):.3f} from one anchor, {M.log_std_reach(lambda_star, tasks):.3f} "
            f"once each of the {tasks} tasks has one")


def cells_for_page(cells: pd.DataFrame) -> pd.DataFrame:
    """:func:`cell_differences` as the chapter shows it: human column names, three significant
    figures (:func:`safecl.sigfig.sig`), the interval in one column."""
    from safecl.sigfig import sig, signed

    shown = pd.DataFrame({
        "metric": cells["metric"], "task": cells["task"],
        "difference of the means": [signed(d) for d in cells["difference"]],
        "95% interval": ["-" if lo != lo else f"[{sig(lo)}, {sig(hi)}]"
                         for lo, hi in zip(cells["ci_low"], cells["ci_high"])],
        "told apart": ["no" if same else "yes" for same in cells["same"]],
        "seeds": cells["seeds"],
    })
    if "p (max-T)" in cells:
        shown["p, whole table (max-T)"] = [sig(p) for p in cells["p (max-T)"]]
    return shown
