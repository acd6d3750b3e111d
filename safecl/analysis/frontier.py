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

import pandas as pd

from safecl import stats as S
from safecl.analysis import forgetting as FG
from safecl.analysis.drift import run_drift
from safecl.grid.specs import RunSpec
from safecl.studies import ewc_frontier as F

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


def point_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per (arm, lambda), in :data:`~safecl.studies.ewc_frontier.ARMS` order: the seeds, and per
    quantity its mean over seeds with ``<q>_low`` / ``<q>_high`` (the seed bootstrap interval,
    :func:`safecl.stats.mean_interval`), and ``normaliser_share`` of the nominal forgetting
    (:func:`~safecl.analysis.forgetting.normaliser_share`) with its interval, where the
    decomposition is there."""
    out = []
    order = {name: i for i, name in enumerate(F.ARM_NAMES)}
    for (arm, lam), group in rows.groupby(["arm", "lambda"], sort=False):
        entry = {"arm": arm, "lambda": lam, "seeds": int(group["seed"].nunique())}
        for q in QUANTITIES:
            values = group[q].to_numpy(dtype=float)
            entry[q] = float(values.mean())
            entry[f"{q}_low"], entry[f"{q}_high"] = S.mean_interval(
                values, min_seeds=MIN_SEEDS_FOR_INTERVAL)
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


def choice(rows: pd.DataFrame) -> dict | None:
    """The rule's choice (:func:`~safecl.studies.ewc_frontier.choose_point`) over the finished
    points; None until the control has a finished run."""
    finals = rows[["arm", "lambda", "seed", "retention", "plasticity"]]
    if not ((finals["arm"] == F.CONTROL[0]) & (finals["lambda"] == F.CONTROL[1])).any():
        return None
    return F.choose_point(finals)
