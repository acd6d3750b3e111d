"""The grid driver loop, shared by every backend: which runs to start, when, and what they did.

:func:`drive` skips the runs whose folders already hold a finished run (``cached``), starts the
others up to a limit (a run declared a fork of another, ``RunSpec.fork_from``, is forked from it
first where it can be: :func:`~safecl.grid.fork.fork_spec`), collects each one as it ends
and prints a status table now and then. Where a run executes is an :class:`Executor`'s
business: worker processes on this machine (:mod:`safecl.grid.local_backend`) or Ray
tasks (:mod:`safecl.grid.ray_backend`). This module imports neither.

Ctrl-C or SIGTERM stops the grid cleanly: nothing new starts, and the executor is asked, on every
pass of the loop until the last run has ended, to have its runs stop after their current epoch
(each checkpoints first, so the next grid call carries on where they stopped).
"""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol, Sequence

import pandas as pd

from safecl import columns as C
from safecl.grid.fork import fork_spec
from safecl.identity import config_hash
from safecl.grid.specs import RunSpec
from safecl.runfolder import GRID_LOCK_NAME, FolderLock, RunFolder, SafeclError

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclass
class RunOutcome:
    spec: RunSpec
    folder: Path
    state: str
    """``finished``, ``stopped`` (interrupted, resumable), ``failed``, ``busy`` (another process
    holds the run folder) or ``cached``."""
    message: str = ""


class Executor(Protocol):
    """Where the runs of a grid execute; the driver names each run by its index in the grid.

    A job is one run, or a batch of runs that differ only in seed trained in one process
    (:mod:`safecl.training.seed_batch`); its keys are its runs' indices."""

    def start(self, keys: tuple[int, ...], specs: Sequence[RunSpec], folders: Sequence[Path]) -> None:
        """Start one job: training ``specs`` into ``folders`` (resuming them), one process."""

    def wait(self, stopping: bool) -> list[tuple[int, str, str]]:
        """The runs whose jobs ended since the last call, as ``(key, state, message)``; when none
        has, block a little first (the loop's pace). ``stopping``: the grid was interrupted,
        which explains a job that ended without a word."""

    def stop(self) -> None:
        """Ask every running run to stop after its current epoch; called again on every pass."""


def lock_results(results: Path) -> FolderLock:
    """The driver's lock on a results folder: one grid driver per folder at a time."""
    results.mkdir(parents=True, exist_ok=True)
    return FolderLock(results, GRID_LOCK_NAME, what="results folder of a grid").acquire()


def live_row(spec: RunSpec, folder: Path, state: str) -> dict:
    """State, epoch, steps/s and ETA of one run, read from its folder."""
    cfg, run = spec.config, RunFolder(folder)
    try:
        epoch = run.status().get("epoch", 0)
    except (SafeclError, OSError):
        epoch = 0
    sps, eta = float("nan"), float("nan")
    if run.progress_path.exists():
        try:
            df = run.progress([C.EPOCH, C.TIME_TOTAL])
            if len(df):
                epoch = int(df[C.EPOCH].iloc[-1])
                per_epoch = df[C.TIME_TOTAL].tail(5).mean()
                sps = cfg.steps_per_epoch / per_epoch
                eta = per_epoch * (cfg.total_epochs - epoch)
        except (SafeclError, ValueError, OSError):  # a log being written, or damaged: no rate
            pass
    return {"run": spec.name, "state": state, "epoch": f"{epoch}/{cfg.total_epochs}",
            "steps/s": round(sps) if sps == sps else "", "ETA s": round(eta) if eta == eta else ""}


def format_status_table(rows: list[dict]) -> str:
    """The grid's live status rows (one per run, :func:`live_row`) as a text table."""
    return pd.DataFrame(rows).to_string(index=False) if rows else "(no runs)"


def seed_batches(specs: Sequence[RunSpec], keys: Sequence[int], size: int) -> list[tuple[int, ...]]:
    """The runs ``keys`` of ``specs`` as jobs: runs that differ only in seed, and can train as
    one batch (:func:`~safecl.training.seed_batch.seed_batch_refusal`), in batches of at most
    ``size`` (in the order of their first run); every other run a job of its own."""
    if size <= 1:
        return [(key,) for key in keys]
    from safecl.training.seed_batch import seed_batch_refusal

    groups: dict[object, list[int]] = {}
    jobs: list[list[int]] = []
    for key in keys:
        cfg = specs[key].config
        if seed_batch_refusal([cfg]) is not None:
            jobs.append([key])
            continue
        group = groups.setdefault(config_hash(cfg.replace(seed=0)), [])
        if not group or len(jobs[group[-1]]) >= size:
            jobs.append([])
            group.append(len(jobs) - 1)
        jobs[group[-1]].append(key)
    return [tuple(job) for job in jobs]


def drive(specs: Sequence[RunSpec], results: Path, executor: Executor, limit: int | None,
          report: Callable[[str], None] | None, report_every: float,
          seeds_per_process: int = 1) -> list[RunOutcome]:
    """Run the unfinished specs on ``executor``, at most ``limit`` jobs at once (None: all at
    once), runs that differ only in seed packed ``seeds_per_process`` to a job
    (:func:`seed_batches`).

    The caller holds the results folder's lock (:func:`lock_results`). Returns one outcome per
    spec, in the specs' order; the status table goes to ``report`` every ``report_every``
    seconds and once at the end.
    """
    outcomes: dict[int, RunOutcome] = {}
    pending: list[int] = []
    for i, spec in enumerate(specs):
        folder = spec.folder(results)
        if RunFolder(folder).is_finished():
            outcomes[i] = RunOutcome(spec, folder, "cached")
        else:
            pending.append(i)
    jobs = seed_batches(specs, pending, seeds_per_process)
    limit = limit or len(jobs) or 1
    running: list[set[int]] = []  # the jobs started, each the runs of it not yet ended
    interrupted = {"flag": False}

    def on_signal(signum, frame):  # noqa: ARG001
        interrupted["flag"] = True

    previous = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}
    last_report = 0.0
    try:
        while jobs or running:
            while jobs and len(running) < limit and not interrupted["flag"]:
                job = jobs.pop(0)
                for i in job:
                    forked = fork_spec(specs[i], results)
                    if forked and report is not None:
                        report(forked)
                executor.start(job, [specs[i] for i in job], [specs[i].folder(results) for i in job])
                running.append(set(job))
            if interrupted["flag"]:
                executor.stop()
                jobs.clear()
            if running:
                for i, state, message in executor.wait(interrupted["flag"]):
                    outcomes[i] = RunOutcome(specs[i], specs[i].folder(results), state, message)
                    for job in running:
                        job.discard(i)
                running = [job for job in running if job]
            now = time.monotonic()
            if report is not None and (now - last_report >= report_every or not (jobs or running)):
                busy = set().union(*running)
                rows = [live_row(spec, spec.folder(results), outcomes[i].state if i in outcomes
                                 else ("running" if i in busy else "pending"))
                        for i, spec in enumerate(specs)]
                report(format_status_table(rows))
                last_report = now
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    return [outcomes[i] for i in sorted(outcomes)]
