"""Run a list of :class:`~safecl.grid.specs.RunSpec` and report on them.

One small interface, :func:`run_grid`, with a backend per place the runs can go:

- ``local``: one worker process per run, at most ``max_parallel`` at once (default: the
  machine's cores), each pinned to one torch thread so runs do not fight over cores
  (:mod:`safecl.grid.local_backend`);
- ``ray``: each run a Ray task declaring one CPU (:mod:`safecl.grid.ray_backend`).

Both go through one driver loop (:mod:`safecl.grid.driver`). Every run is
``train(..., resume=True)`` into its cache folder, so a finished run is skipped, a half-finished
one resumes from its checkpoint and a missing one starts. Interrupting the driver (Ctrl-C or
SIGTERM) asks every running worker to stop after its current epoch; each checkpoints first, so
the next call carries on where they stopped.

One driver per results folder: the driver holds ``<results>/.grid.lock`` (a second one fails at
once), and each worker holds its run folder's lock (:mod:`safecl.runfolder`), so a ``safecl
train`` on the same folder cannot interleave with it.

This module also reads a grid's progress back without running anything (:func:`grid_status`)
and picks the default layout of runs over cores (:func:`default_layout`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import pandas as pd

from safecl import columns as C
from safecl.grid.driver import RunOutcome, format_status_table, live_row, lock_results
from safecl.grid.specs import RunSpec
from safecl.grid.local_backend import run_local
from safecl.runfolder import RunFolder, SafeclError

BACKENDS = ("local", "ray")
__all__ = ["BACKENDS", "RunOutcome", "default_layout", "format_status_table", "grid_status",
           "live_row", "lock_results", "run_grid", "run_local", "summarize"]


def default_layout(cores: int, max_parallel: int | None = None, processes: int | None = None,
                   max_processes: int | None = None) -> tuple[int, int]:
    """``(runs at once, processes per run)`` for a machine with ``cores`` cores.

    By default one process per run and one run per core: on the paper study this gives more
    steps per second than one run at a time with ``processes=cores`` (each run's env stepping
    and updates scale less than linearly over processes; ``benchmarks/grid_layout.py`` measures
    both, the Performance chapter has the numbers). Given one of the two, the other fills the
    cores: ``processes=2`` alone means ``cores // 2`` runs at once. A filled-in process count is
    capped at ``max_processes`` (a run's environments).
    """
    if processes is None:
        processes = 1 if max_parallel is None else max(cores // max_parallel, 1)
        processes = min(processes, max_processes or processes)
    if max_parallel is None:
        max_parallel = max(cores // processes, 1)
    return max_parallel, processes


def _seconds_per_epoch(folder: Path, last: int = 20) -> float:
    """Mean wall seconds of the run's last ``last`` epochs (``Time/Total``); NaN if none."""
    try:
        df = RunFolder(folder).progress([C.TIME_TOTAL])
    except (SafeclError, OSError):
        return float("nan")
    return float(df[C.TIME_TOTAL].tail(last).mean()) if len(df) else float("nan")


def grid_status(specs: Sequence[RunSpec], results: str | Path, parallel: int) -> tuple[pd.DataFrame, str]:
    """What a grid has done, read from its run folders (nothing is run): one row per run (state,
    epochs done, the wall seconds per epoch of its last 20 epochs, the seeds of the batch its last
    sitting trained in, :mod:`safecl.training.seed_batch`) and a summary line with the estimated
    time left.

    The estimate charges every missing epoch at the mean seconds per epoch measured on runs of
    the same robot and algorithm (else of the same robot, else of any run), and divides by
    ``parallel``, the runs the grid trains at once: the rate in the logs was measured under that
    sharing, so the two cancel for the default layout.
    """
    rows = []
    for spec in specs:
        folder = spec.folder(results)
        try:
            status = RunFolder(folder).status()
        except (SafeclError, OSError):
            status = {"state": "unreadable", "epoch": 0}
        epoch = int(status.get("epoch", 0) or 0)
        state = status.get("state", "missing")
        if state == "running":
            state = "partial"  # the grid is not asked whether it runs; the folder says how far
        sittings = status.get("sittings") or [{}]
        batch = sittings[-1].get("seed_batch") if isinstance(sittings[-1], dict) else None
        rows.append({"run": spec.name, "group": spec.group, "robot": spec.config.robot,
                     "algo": spec.config.algo, "state": state, "epochs": epoch,
                     "of": spec.config.total_epochs,
                     "s/epoch": _seconds_per_epoch(folder) if epoch else float("nan"),
                     "seed batch": ",".join(map(str, batch)) if batch else "-"})
    table = pd.DataFrame(rows)
    if table.empty:
        return table, "no runs"
    rates = table.dropna(subset=["s/epoch"])
    overall = rates["s/epoch"].mean() if len(rates) else float("nan")
    by_pair = rates.groupby(["robot", "algo"])["s/epoch"].mean().to_dict()
    by_robot = rates.groupby("robot")["s/epoch"].mean().to_dict()
    left = 0.0
    for row in table.itertuples():
        rate = by_pair.get((row.robot, row.algo), by_robot.get(row.robot, overall))
        left += (row.of - row.epochs) * rate
    left /= max(parallel, 1)
    done, total = int(table["epochs"].sum()), int(table["of"].sum())
    finished = int((table["state"] == "finished").sum())
    eta = "unknown (no epoch timed yet)" if left != left else f"{left / 3600:.1f} h"
    summary = (f"{finished}/{len(table)} runs finished, {done}/{total} epochs done "
               f"({done / total:.0%}); estimated time left at the logged rate, {parallel} at once: {eta}")
    return table, summary


def run_grid(
    specs: Sequence[RunSpec],
    results: str | Path,
    backend: str = "local",
    max_parallel: int | None = None,
    address: str | None = None,
    report: Callable[[str], None] | None = print,
    report_every: float = 30.0,
    seeds_per_process: int = 1,
) -> list[RunOutcome]:
    """Run what is missing, resume what is half-done, skip what is finished; runs that differ
    only in seed ``seeds_per_process`` to a process (:func:`~safecl.grid.driver.seed_batches`)."""
    if backend == "local":
        return run_local(specs, results, max_parallel, report, report_every, seeds_per_process)
    if backend == "ray":
        from safecl.grid.ray_backend import run_ray

        return run_ray(specs, results, address=address, max_parallel=max_parallel, report=report,
                       report_every=report_every, seeds_per_process=seeds_per_process)
    raise ValueError(f"unknown backend {backend!r}; choose from {BACKENDS}")


def summarize(outcomes: Sequence[RunOutcome]) -> str:
    counts: dict[str, int] = {}
    for o in outcomes:
        counts[o.state] = counts.get(o.state, 0) + 1
    failed = [f"  {o.spec.name} ({o.state}): {o.message}" for o in outcomes
              if o.state in ("failed", "busy")]
    return ", ".join(f"{n} {state}" for state, n in sorted(counts.items())) + (
        "\n" + "\n".join(failed) if failed else "")

