"""The EWC frontier's numbers: per point, what it remembers, what it learns, how far it moved.

For every finished run of :mod:`safecl.studies.ewc_frontier` (and of the lambda study it
reuses), one row (:func:`run_rows`): its point (arm, lambda), its seed, and

- ``retention`` and ``plasticity``: its final nominal and back returns (deterministic evaluation,
  the mean over the last :data:`~safecl.studies.working_ewc.FINAL_EPOCHS` epochs of the back
  visit), what the choice rule reads;
- ``weight_drift``, ``log_std_move`` and ``normaliser_shift``: the back snapshot against the
  nominal one (:mod:`safecl.analysis.drift`);
- ``then``, ``now``, ``old_normaliser``: the forgetting decomposition's three returns of nominal
  at the end of back (:mod:`safecl.analysis.forgetting`), where it has been computed.

:func:`point_table` summarises them per point with 95% bootstrap intervals over seeds (none for
fewer than :data:`MIN_SEEDS_FOR_INTERVAL` seeds).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from safecl import columns as C
from safecl import metrics as M
from safecl import stats as S
from safecl.analysis import forgetting as FG
from safecl.analysis.drift import run_drift
from safecl.grid.specs import RunSpec
from safecl.sigfig import sig
from safecl.studies import ewc_frontier as F
from safecl.studies.working_ewc import FINAL_EPOCHS

MIN_SEEDS_FOR_INTERVAL = S.MIN_SEEDS
"""Fewer seeds than this get a mean but no interval (the book's one minimum,
:data:`safecl.stats.MIN_SEEDS`): a bootstrap of two values is their range."""

QUANTITIES = ("retention", "plasticity", "weight_drift", "log_std_move", "normaliser_shift")


def run_row(spec: RunSpec, results: str | Path) -> dict | None:
    """The row of one run (None unless it is finished)."""
    row = F.final_row(spec, results)
    if row is None:
        return None
    folder = spec.folder(results)
    drift = run_drift(folder).set_index("visit")
    row.update({k: float(drift.loc[1, k]) for k in ("weight_drift", "log_std_move", "normaliser_shift")})
    decomposition = FG.cached_decomposition(results, folder)
    if decomposition is not None and len(decomposition):
        first = decomposition.iloc[0]
        row.update(then=float(first["then"]), now=float(first["now"]),
                   old_normaliser=float(first["old_normaliser"]))
    return row


def run_rows(specs: Sequence[RunSpec], results: str | Path) -> pd.DataFrame:
    """One row per finished run of ``specs`` (see the module docstring)."""
    rows = [row for spec in specs if (row := run_row(spec, results)) is not None]
    columns = ["arm", "lambda", "seed", *QUANTITIES, "then", "now", "old_normaliser"]
    return pd.DataFrame(rows, columns=columns)


def _seed_means(group: pd.DataFrame, quantities: Sequence[str]) -> dict:
    """``seeds``, and per quantity its mean over ``group``'s rows (one a seed) with ``<q>_low`` /
    ``<q>_high``, the seed bootstrap interval (:func:`safecl.stats.mean_interval`)."""
    entry = {"seeds": int(group["seed"].nunique())}
    for q in quantities:
        values = group[q].to_numpy(dtype=float)
        entry[q] = float(values.mean())
        entry[f"{q}_low"], entry[f"{q}_high"] = S.mean_interval(values, min_seeds=MIN_SEEDS_FOR_INTERVAL)
    return entry


def point_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per (arm, lambda), in :data:`~safecl.studies.ewc_frontier.ARMS` order: the seeds, and per
    quantity its mean over seeds with ``<q>_low`` / ``<q>_high`` (the seed bootstrap interval,
    :func:`safecl.stats.mean_interval`), and ``normaliser_share`` of the nominal forgetting
    (:func:`~safecl.analysis.forgetting.normaliser_share`) with its interval, where the
    decomposition is there."""
    out = []
    order = {name: i for i, name in enumerate(F.ARM_NAMES)}
    for (arm, lam), group in rows.groupby(["arm", "lambda"], sort=False):
        entry = {"arm": arm, "lambda": lam, **_seed_means(group, QUANTITIES)}
        decomposed = group.dropna(subset=["then", "now", "old_normaliser"])
        share = FG.normaliser_share(FG.combine(decomposed)) if len(decomposed) else None
        entry["normaliser_share"] = share["share"] if share else float("nan")
        entry["normaliser_share_low"], entry["normaliser_share_high"] = (
            share["interval"] if share else (float("nan"), float("nan")))
        out.append(entry)
    table = pd.DataFrame(out)
    if table.empty:
        return table
    table["_order"] = table["arm"].map(order)
    return table.sort_values(["_order", "lambda"]).drop(columns="_order").reset_index(drop=True)


def reference_table(specs: Sequence[RunSpec], results: str | Path) -> pd.DataFrame:
    """Per reference agent (:data:`~safecl.studies.ewc_frontier.REFERENCES`, its finished runs
    of ``specs``, the study's ``references`` stage): ``agent``, ``seeds``, and ``retention`` and
    ``plasticity`` as the points have them, means over seeds with ``_low`` / ``_high`` intervals."""
    rows = pd.DataFrame([row for spec in specs if (row := F.reference_row(spec, results)) is not None],
                        columns=["agent", "seed", "retention", "plasticity"])
    out = [{"agent": agent, **_seed_means(group, ("retention", "plasticity"))}
           for agent, group in rows.groupby("agent", sort=False)]
    return pd.DataFrame(out, columns=["agent", "seeds", "retention", "retention_low", "retention_high",
                                      "plasticity", "plasticity_low", "plasticity_high"])


def choice(rows: pd.DataFrame) -> dict | None:
    """The rule's choice (:func:`~safecl.studies.ewc_frontier.choose_point`) over the finished
    points; None until the control has a finished run."""
    finals = rows[["arm", "lambda", "seed", "retention", "plasticity"]]
    if not ((finals["arm"] == F.CONTROL[0]) & (finals["lambda"] == F.CONTROL[1])).any():
        return None
    return F.choose_point(finals)


def _point(table: pd.DataFrame, arm: str, lam: float) -> pd.Series | None:
    hit = table[(table["arm"] == arm) & (table["lambda"] == lam)]
    return None if hit.empty else hit.iloc[0]


def _interval(row: pd.Series, q: str, digits: int = 0) -> str:
    low, high = row[f"{q}_low"], row[f"{q}_high"]
    return "" if low != low else f" [{low:.{digits}f}, {high:.{digits}f}]"


def findings(table: pd.DataFrame, bar: float, labels: dict[str, str],
             references: pd.DataFrame | None = None) -> list[str]:
    """What the frontier shows, one sentence per finding, each from ``table``
    (:func:`point_table`) and the rule's plasticity ``bar``; ``labels`` names the arms and the
    reference agents. The sentences say only what the points measured: where a point is
    missing, its sentence is left out.

    1. Which arms keep PPO's plasticity, and up to which lambda (the largest eligible lambda of
       each arm, or none).
    2. What anchoring the normaliser alone does (its lambda 0 against the control).
    3. What freeing the log-std does over the lambdas both normaliser-anchored arms ran: how far
       the log-std moves, and how far plasticity follows.
    4. The strong end: each arm's strongest point, its plasticity, retention and weight drift
       beside PPO's drift.
    5. Each reference agent of ``references`` (:func:`reference_table`; CPO): its retention and
       plasticity, whether it clears the bar, and how many of the points are above it on both
       axes (a point dominates it) and below it on both (it dominates the point).
    """
    control = _point(table, *F.CONTROL)
    if control is None:
        return []
    out = []
    reach = []
    for arm in F.ARMS:
        part = table[table["arm"] == arm.name]
        if part.empty:
            continue
        kept = part[part["plasticity"] >= bar]
        if kept.empty:
            reach.append(f"{labels[arm.name]} at none of its points")
        elif kept["lambda"].max() == 0:
            reach.append(f"{labels[arm.name]} only at lambda 0 (no penalty)")
        else:
            reach.append(f"{labels[arm.name]} up to lambda = {kept['lambda'].max():g}")
    out.append(f"Plasticity of at least {bar:.0f} (90% of PPO's {control['plasticity']:.0f}) is kept by "
               + "; by ".join(reach) + ".")
    anchored_zero = _point(table, "normaliser-anchored", 0.0)
    if anchored_zero is not None:
        share = anchored_zero["plasticity"] / control["plasticity"]
        out.append(f"Anchoring the normaliser alone (lambda 0) moves retention from {control['retention']:.0f}"
                   f"{_interval(control, 'retention')} to {anchored_zero['retention']:.0f}{_interval(anchored_zero, 'retention')} "
                   f"and plasticity from {control['plasticity']:.0f}{_interval(control, 'plasticity')} to "
                   f"{anchored_zero['plasticity']:.0f}{_interval(anchored_zero, 'plasticity')} ({share:.0%} of PPO's"
                   + (", below the bar)." if anchored_zero["plasticity"] < bar else ")."))
    pinned, free = (table[table["arm"] == name].set_index("lambda")
                    for name in ("normaliser-anchored", "normaliser-anchored-std-free"))
    shared = sorted(set(pinned.index) & set(free.index))
    if shared:
        moved_free, moved_pinned = free.loc[shared, "log_std_move"], pinned.loc[shared, "log_std_move"]
        gained = free.loc[shared, "plasticity"] - pinned.loc[shared, "plasticity"]
        reached = int((free.loc[shared, "plasticity"] >= bar).sum())
        out.append(f"Freeing the log-std keeps it moving, not the learning: over the lambdas both anchored arms ran "
                   f"({shared[0]:g}-{shared[-1]:g}) the free log-std moves {moved_free.max():+.2f} to {moved_free.min():+.2f} "
                   f"over the back visit (penalised: {moved_pinned.max():+.2f} to {moved_pinned.min():+.2f}; PPO: "
                   f"{control['log_std_move']:+.2f}), and plasticity changes by {gained.min():+.0f} to {gained.max():+.0f}; "
                   + (f"it reaches the bar at {reached} of those {len(shared)} lambdas." if reached
                      else f"at none of those {len(shared)} lambdas does it reach the bar."))
    ends = []
    for arm in F.ARMS:
        part = table[table["arm"] == arm.name]
        if len(part) and part["lambda"].max() > 0:
            top = part.loc[part["lambda"].idxmax()]
            ends.append(f"{labels[arm.name]} at lambda = {top['lambda']:g}: plasticity {top['plasticity']:.0f}, "
                        f"retention {top['retention']:.0f}, weights moved {sig(top['weight_drift'], 2)} rms")
    if ends:
        out.append(f"At each arm's strongest lambda (PPO's weights move "
                   f"{sig(control['weight_drift'], 2)} rms over the back visit): " + "; ".join(ends) + ".")
    for _, ref in (() if references is None else references.iterrows()):
        above = int(((table["retention"] > ref["retention"]) & (table["plasticity"] > ref["plasticity"])).sum())
        below = int(((table["retention"] < ref["retention"]) & (table["plasticity"] < ref["plasticity"])).sum())
        out.append(f"{labels.get(ref['agent'], ref['agent'])} on the same two tasks ({ref['seeds']:.0f} seeds) retains "
                   f"{ref['retention']:.0f}{_interval(ref, 'retention')} and learns back to {ref['plasticity']:.0f}"
                   f"{_interval(ref, 'plasticity')} ({'at or above' if ref['plasticity'] >= bar else 'below'} the bar); "
                   f"{above} of the {len(table)} points are above it on both axes, {below} below it on both.")
    return out


def published_points(runs) -> pd.DataFrame:
    """The authors' published lambda runs (``{lambda: Run}``, their live anchors, seed 0) on the
    frontier's axes: per lambda, ``retention`` and ``plasticity`` read as the rule reads ours
    (their evaluations on nominal, deterministic, and on the leg task, sampled: the mean over the last
    :data:`~safecl.studies.working_ewc.FINAL_EPOCHS` epochs of back), beside ``back_training``,
    their training return (``Metrics/EpRet``) over the same epochs, and ``plasticity_best``, the
    highest evaluation on the second task at any epoch of its visit. A run that stops before the
    end of back is left out."""
    rows = []
    for lam, run in sorted(runs.items()):
        final = M.lambda_final_returns({lam: run}, epochs_per_task=run.epochs_per_task,
                                       last=FINAL_EPOCHS).iloc[0]
        if not final["complete"]:
            continue
        second = M.eval_series(run, "second", (run.sequence or ("nominal", "back"))[-1])
        rows.append({"lambda": float(lam), "retention": float(final["nominal"]),
                     "plasticity": float(final["second"]),
                     "plasticity_best": float(np.nanmax(second[run.epochs_per_task:])),
                     "back_training": float(run.progress[C.RETURN].iloc[-FINAL_EPOCHS:].mean())})
    return pd.DataFrame(rows, columns=["lambda", "retention", "plasticity", "plasticity_best",
                                       "back_training"])
