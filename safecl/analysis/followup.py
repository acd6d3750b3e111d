"""The chapter "The authors' follow-up study": what its code and logs show, beside our runs.

The follow-up (:mod:`safecl.followup`) runs the first paper's HalfCheetah and Ant sequence with
more agents. This module computes what the chapter shows of it, from its logs
(:func:`safecl.metrics.load_followup_runs`) and from this study's runs:

- :func:`compare_logs`, two agents' logs seed by seed, column by column: which are equal, and
  from which epoch they part (their cost-loss variant equals their PPO+EWC; their CF-EWC equals
  it until the first task ends);
- :func:`seed_scores` and :func:`pairwise`, their statistical comparison: per seed the mean over
  tasks of the final reward and of the total cost, and the normalised forgetting; then every
  pair of agents by the two-sided Mann-Whitney U test (:mod:`safecl.reporting.ranks`) against
  their Bonferroni threshold, beside this project's seed bootstrap of the difference of the means
  (:func:`safecl.analysis.working_ewc_verdicts.mean_difference`);
- :func:`metric_table`, Tables I/II-style cells of theirs and ours, one table per robot and
  metric, numbers to three significant figures;
- :func:`our_specs`, this study's runs of the agents both studies ran (:func:`our_labels`).
"""

from __future__ import annotations

import itertools
import math
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from safecl import columns as C
from safecl import followup as F
from safecl import metrics as M
from safecl.grid.specs import RunSpec, study_specs
from safecl.analysis.working_ewc_verdicts import mean_difference
from safecl.reporting.ranks import mann_whitney_u, smallest_p
from safecl.sigfig import sig
from safecl.study import TASKS

ALPHA = 0.05
"""The level of their tests, before Bonferroni's correction."""

TESTED_METRICS: Mapping[str, str] = {
    "final_reward": "final reward",
    "normalized_forgetting": "normalised forgetting",
    "total_cost": "total cost",
}
"""The per-seed scores their tests compare, and how the chapter names them (each the mean over
the three tasks; :func:`seed_scores`)."""

LOWER_IS_BETTER = {"final_reward": False, "normalized_forgetting": True, "total_cost": True}

SHORT_LABELS: Mapping[str, str] = {
    "ppo": "PPO", "cpo": "CPO", "cppo-pid": "CPPO-PID", "ppo-lag": "PPO-Lag", "ppo-ewc": "PPO+EWC",
    "replay": "Exp. Replay", "safe-ewc": "Safe EWC",
}
"""Our agents as the pairwise tables name them (their seven tested agents), where every EWC agent
has the authors' EWC."""

OUR_LABELS: Mapping[str, str] = {
    "ppo": "PPO", "cpo": "CPO", "cppo-pid": "CPPO-PID", "ppo-lag": "PPO-Lag",
    "ppo-ewc": f"PPO+EWC, {M.AUTHORS_EWC}", "safe-ewc": f"Safe EWC, {M.AUTHORS_EWC}",
    "cf-ewc": f"CF-EWC, {M.AUTHORS_EWC}", "replay": "Replay PPO",
}
"""Our runs beside theirs, by their agent's key: the agents both studies ran, the EWC agents with
the authors' live anchors as their code has them (PPO+EWC and Safe EWC the paper study's runs;
CF-EWC, CPPO-PID and replay PPO the follow-up study's, :mod:`safecl.studies.followup`)."""

WORKING = ("cf-ewc-working", "ppo-ewc-working")
"""The two rows with the working EWC at the EWC frontier's choice: CF-EWC (the follow-up study's)
and PPO+EWC (the frontier's paper-scale stage), the pair that says whether a cost-weighted
Fisher changes anything once the penalty has a gradient."""


def our_labels(choice=None, robot: str = "halfcheetah") -> dict[str, str]:
    """:data:`OUR_LABELS` and, once the frontier has its ``choice``, the two :data:`WORKING` rows
    of ``robot`` (named by :func:`safecl.studies.frontier_scale.chosen_label`, CF-EWC's in
    PPO+EWC's words; on Ant with the learned-task gate)."""
    from safecl.studies import frontier_scale as FS

    labels = dict(OUR_LABELS)
    if choice is not None:
        labels["cf-ewc-working"] = FS.chosen_label("ppo-ewc", choice, robot, name="CF-EWC")
        labels["ppo-ewc-working"] = FS.chosen_label("ppo-ewc", choice, robot)
    return labels


def our_specs(profile: str, robot: str, choice=None) -> dict[str, list[RunSpec]]:
    """``{key: specs}`` of this study's runs of the agents the follow-up also ran, by the keys of
    :func:`our_labels` (the profile's seeds): the shared agents as the paper and working-EWC
    studies ran them, CF-EWC and replay PPO from the follow-up study, and at the frontier's
    ``choice`` the working CF-EWC and PPO+EWC (on Ant with the learned-task gate)."""
    from safecl.studies import followup as FS_study
    from safecl.studies import frontier_scale as FS

    specs = {algo: study_specs(profile, (robot,), (algo,)) for algo in OUR_LABELS
             if algo not in ("cf-ewc", "replay")}
    specs["cf-ewc"] = FS_study.row_runs(profile, robot, "cf-ewc-authors", choice)
    specs["replay"] = FS_study.row_runs(profile, robot, "replay-ppo", choice)
    if choice is not None:
        specs["cf-ewc-working"] = FS_study.row_runs(profile, robot, "cf-ewc-working", choice)
        specs["ppo-ewc-working"] = study_specs(profile, (robot,), ("ppo-ewc",),
                                               **FS.choice_settings(choice, robot))
    return {key: group for key, group in specs.items() if group}


# --- their logs against each other ---------------------------------------------------------------


def compare_logs(a: Sequence[M.Run], b: Sequence[M.Run], skip: tuple[str, ...] = (C.TIME_PREFIX,),
                 expected: tuple[str, ...] = (C.LOSS_EWC,)) -> pd.DataFrame:
    """Two agents' logs, seed by seed (the seeds both have): the epochs, the columns both logs
    have but ``skip`` (wall time, which differs between any two runs), how many are equal in every
    epoch (NaN equal to NaN), the first epoch where some column differs (None when none does),
    the columns that differ there and the median over them, ``expected`` ones aside (the EWC
    penalty's logged value, which differs by construction where the Fisher does), of the relative
    difference."""
    by_seed = {r.seed: r for r in b}
    rows = []
    for run in a:
        other = by_seed.get(run.seed)
        if other is None:
            continue
        x, y = run.progress, other.progress
        common = [c for c in x.columns if c in y.columns and not str(c).startswith(skip)]
        epochs = min(len(x), len(y))
        differs = np.zeros(epochs, dtype=bool)
        equal_columns = 0
        for column in common:
            u, v = x[column].to_numpy()[:epochs], y[column].to_numpy()[:epochs]
            same = (u == v) | (pd.isna(u) & pd.isna(v))
            equal_columns += bool(same.all() and len(x) == len(y))
            differs |= ~same
        first = int(np.argmax(differs)) if differs.any() else None
        parted, relative = [], math.nan
        if first is not None:
            parted = [c for c in common if not (x[c].iloc[first] == y[c].iloc[first]
                                                or (pd.isna(x[c].iloc[first]) and pd.isna(y[c].iloc[first])))]
            sizes = [abs(float(x[c].iloc[first]) - float(y[c].iloc[first])) / abs(float(y[c].iloc[first]))
                     for c in parted if c not in expected and float(y[c].iloc[first]) != 0]
            relative = float(np.median(sizes)) if sizes else math.nan
        rows.append({"seed": run.seed, "epochs": epochs, "columns": len(common),
                     "equal columns": equal_columns,
                     "first differing epoch": None if first is None else first + 1,
                     "differing there": ", ".join(parted), "relative difference": relative})
    return pd.DataFrame(rows)


def equal_in_words(table: pd.DataFrame, a: str, b: str) -> str:
    """:func:`compare_logs` in one sentence: in how many seeds the two logs are equal in every
    compared column, or else from which epochs they part."""
    if table.empty:
        return f"{a} and {b} share no seed"
    n = len(table)
    equal = table["first differing epoch"].isna()
    columns = int(table["columns"].min())
    if equal.all():
        return (f"In all {n} seeds {a} and {b} log the same value in every one of the "
                f"{columns} columns both have (wall time aside) at every one of the "
                f"{int(table['epochs'].min())} epochs")
    firsts = sorted({int(e) for e in table["first differing epoch"].dropna()})
    shown = ", ".join(map(str, firsts))
    return (f"{a} and {b} log the same values in every compared column up to epoch "
            f"{min(firsts) - 1} in {n - int(equal.sum())} of {n} seeds, and part at epoch{'s' * (len(firsts) > 1)} "
            f"{shown}, first in {_first_columns(table)}, by a median relative difference of "
            f"{sig(float(np.nanmedian(table['relative difference'])))}"
            + (f"; {int(equal.sum())} seed(s) never part" if equal.any() else ""))


def _first_columns(table: pd.DataFrame) -> str:
    counts: dict[str, int] = {}
    for text in table["differing there"].dropna():
        for column in filter(None, text.split(", ")):
            counts[column] = counts.get(column, 0) + 1
    common = [c for c, k in sorted(counts.items(), key=lambda kv: -kv[1]) if k == max(counts.values())]
    return ", ".join(f"`{c}`" for c in common[:3])


# --- their statistical comparison -----------------------------------------------------------------


def normalized_forgetting(run: M.Run) -> float:
    """Their normalised forgetting of one run: the mean over tasks of the forgetting in return
    units (return on leaving a task minus return on coming back, the paper convention's rows)
    divided by the mean over tasks of the final reward less the run's first logged return."""
    metrics = M.task_metrics(run, convention="paper")
    forget = np.mean([m["forget"] for m in metrics.values()])
    final = np.mean([m["final_reward"] for m in metrics.values()])
    return float(forget / (final - float(run.progress[C.RETURN].iloc[0])))


def seed_scores(runs: Sequence[M.Run]) -> pd.DataFrame:
    """Per run (seed): the scores their tests compare, :data:`TESTED_METRICS`, each from the paper
    convention's per-task metrics: the final reward and the total cost averaged over the three
    tasks, and :func:`normalized_forgetting`."""
    rows = []
    for run in runs:
        metrics = M.task_metrics(run, convention="paper")
        rows.append({"seed": run.seed,
                     "final_reward": float(np.mean([m["final_reward"] for m in metrics.values()])),
                     "normalized_forgetting": normalized_forgetting(run),
                     "total_cost": float(np.mean([m["total_cost"] for m in metrics.values()]))})
    return pd.DataFrame(rows, columns=["seed", *TESTED_METRICS])


def pairwise(scores: Mapping[str, pd.DataFrame], metric: str, alpha: float = ALPHA,
             reps: int = 10_000, seed: int = 0) -> pd.DataFrame:
    """Every pair of the agents of ``scores`` (``{label: seed_scores}``, in their order) on one
    metric: the Mann-Whitney U of the first, its two-sided p, whether p is below Bonferroni's
    threshold ``alpha`` / (number of pairs), the smallest p the exact test could give with these
    seeds, and the difference of the means (first minus second) with its 95% seed-bootstrap
    interval and whether the interval excludes 0."""
    labels = [k for k, v in scores.items() if len(v)]
    pairs = list(itertools.combinations(labels, 2))
    threshold = alpha / len(pairs) if pairs else math.nan
    rng = np.random.default_rng(seed)
    rows = []
    for a, b in pairs:
        x = scores[a][metric].to_numpy(dtype=float)
        y = scores[b][metric].to_numpy(dtype=float)
        x, y = x[np.isfinite(x)], y[np.isfinite(y)]
        u, p = mann_whitney_u(x, y)
        difference, low, high, holds_zero = mean_difference(x, y, rng, reps)
        rows.append({"pair": f"{a} – {b}", "seeds": f"{len(x)}/{len(y)}", "U": u, "p": p,
                     "below threshold": bool(p < threshold), "smallest p": smallest_p(len(x), len(y)),
                     "difference": difference, "ci_low": low, "ci_high": high,
                     "interval excludes 0": not holds_zero})
    table = pd.DataFrame(rows)
    table.attrs["threshold"] = threshold
    return table


def pairwise_table(table: pd.DataFrame) -> pd.DataFrame:
    """:func:`pairwise` as the chapter shows it: human column names, three significant figures."""
    def interval(row) -> str:
        return "-" if row.ci_low != row.ci_low else f"[{sig(row.ci_low)}, {sig(row.ci_high)}]"

    return pd.DataFrame({
        "pair": table["pair"], "seeds": table["seeds"], "U": table["U"].map(lambda u: f"{u:g}"),
        "p": table["p"].map(sig),
        "passes": table["below threshold"].map({True: "yes", False: "no"}),
        "difference": table["difference"].map(sig),
        "95% interval": [interval(r) for r in table.itertuples()],
        "excludes 0": table["interval excludes 0"].map({True: "yes", False: "no"}),
    })


def tests_summary(tables: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Per metric (``{metric: pairwise table}``), a column: the pairs, the threshold, the smallest
    p the exact test could give, the smallest p found, how many p fall below 0.05 and below the
    threshold, and how many seed-bootstrap intervals exclude 0; one row per quantity."""
    columns = {}
    for metric, table in tables.items():
        if table.empty:
            continue
        columns[TESTED_METRICS.get(metric, metric)] = [
            str(len(table)), sig(table.attrs["threshold"]), sig(float(table["smallest p"].min())),
            sig(float(table["p"].min())), str(int((table["p"] < ALPHA).sum())),
            str(int(table["below threshold"].sum())), str(int(table["interval excludes 0"].sum()))]
    names = ["pairs", "threshold (0.05 / pairs)", "smallest p possible", "smallest p found",
             "pairs with p under 0.05", "pairs passing the threshold", "intervals excluding 0"]
    return pd.DataFrame({"": names, **columns})


# --- tables ----------------------------------------------------------------------------------------


def metric_table(theirs: pd.DataFrame, ours: pd.DataFrame, robot: str, metric: str,
                 their_labels: Mapping[str, str], our_labels: Mapping[str, str],
                 seeds: Mapping[tuple[str, str], int] | None = None) -> M.Table:
    """One metric of one robot, Table I/II style: a block of the follow-up's agents (their logs)
    and a block of ours, a column per task, ``mean ± std`` over seeds to three significant
    figures; ``theirs`` and ``ours`` are :func:`safecl.metrics.tidy` frames, the label maps name
    the agents of each block in order. ``seeds[(block, agent)]`` adds the seed count to a row's
    name."""
    groups, labels, rows, bold = [], [], [], []
    for block, frame, names in (("follow-up's logs", theirs, their_labels), ("this study", ours, our_labels)):
        if frame is None or frame.empty:
            continue
        part = frame[(frame["robot"] == robot) & (frame["metric"] == metric)]
        cells = {(r.agent, r.task): (r.mean, r.std) for r in part.itertuples()}
        for agent, label in names.items():
            if not any((agent, task) in cells for task in TASKS):
                continue
            count = (seeds or {}).get((block, agent))
            groups.append(block)
            labels.append(label + (f" ({count})" if count else ""))
            shown = []
            for task in TASKS:
                mean, std = cells.get((agent, task), (math.nan, math.nan))
                shown.append("-" if mean != mean else f"{sig(mean)} ± {sig(std)}")
            rows.append(shown)
            bold.append([False] * 3)
    return M.Table(columns=list(TASKS), groups=groups, labels=labels, rows=rows,
                   bold=bold, group_title="Runs", label_title="Agent (seeds)",
                   caption=f"{M.ROBOT_LABELS[robot]}, {M.metric_heading(metric)}: mean ± std over seeds")


def their_labels(robot: str, agents: Sequence[str] | None = None) -> dict[str, str]:
    """``{agent: label}`` of the follow-up's agents run on ``robot`` (all, or those of ``agents``)."""
    return {key: a.label for key, a in F.AGENTS.items()
            if robot in a.files and (agents is None or key in agents)}


def told_apart_in_words(cells: pd.DataFrame) -> str:
    """A :func:`safecl.analysis.working_ewc_verdicts.cell_differences` table in one clause: the
    cells whose interval excludes 0, each with the difference of the means (first minus second),
    and the max-T test of the whole table; "no cell" when none is told apart."""
    told = cells[~cells["same"]]
    parts = [f"{r.metric} on {r.task} ({'+' if r.difference > 0 else ''}{sig(r.difference)})"
             for r in told.itertuples()]
    text = (f"{len(told)} of {len(cells)} cells told apart"
            + (f": {'; '.join(parts)}" if parts else ""))
    tested = cells.attrs.get("permutation")
    if tested is not None and np.isfinite(tested.p_value):
        splits = f"all {tested.splits}" if tested.exact else f"{tested.splits - 1} random"
        adjusted = int((cells["p (max-T)"] < ALPHA).sum())
        text += (f"; the whole table as one max-T test over {splits} splits of the seeds: "
                 f"p = {sig(tested.p_value)}, "
                 + ("consistent with one agent" if tested.p_value >= ALPHA
                    else f"{adjusted} cell{'s' * (adjusted != 1)} told apart after the adjustment"))
    return text
