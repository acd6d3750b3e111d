"""Run a list of :class:`~safecl.experiments.grid.RunSpec` and report on them.

One small interface, :func:`run_grid`, with a backend per place the runs can go:

- ``local``: one worker process per run, at most ``max_parallel`` at once (default: the
  machine's cores), each pinned to one torch thread so runs do not fight over cores;
- ``ray``: each run a Ray task declaring one CPU (:mod:`safecl.experiments.ray_backend`).

Every run is ``train(..., resume=True)`` into its cache folder, so a finished run is skipped, a
half-finished one resumes from its checkpoint and a missing one starts. Interrupting the driver
(Ctrl-C or SIGTERM) asks every running worker to stop after its current epoch; each checkpoints
first, so the next call carries on where they stopped.

One driver per results folder: the driver holds ``<results>/.grid.lock`` (a second one fails at
once), and each worker holds its run folder's lock (:mod:`safecl.runfolder`), so a ``safecl
train`` on the same folder cannot interleave with it. A worker that dies (killed, out of memory)
is reported as failed and the other runs go on; workers die with the driver (SIGTERM through
``PR_SET_PDEATHSIG``, and a parent check after every epoch), so a killed driver leaves no
orphan writing into the results.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import pandas as pd

from safecl import columns as C
from safecl._processes import die_with_parent, parent_alive
from safecl.config import TrainConfig
from safecl.experiments.grid import RunSpec
from safecl.runfolder import (
    GRID_LOCK_NAME,
    FolderLock,
    RunBusyError,
    SafeclError,
    describe_os_error,
    is_finished_run,
)
from safecl.train import NonFiniteLossError, run_status

BACKENDS = ("local", "ray")


@dataclass
class RunOutcome:
    spec: RunSpec
    folder: Path
    state: str
    """``finished``, ``stopped`` (interrupted, resumable), ``failed``, ``busy`` (another process
    holds the run folder) or ``cached``."""
    message: str = ""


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


def _pin_threads() -> None:
    """One thread per run for torch and the BLAS libraries: parallelism comes from runs."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _worker(config: dict, folder: str, conn, parent_pid: int | None = None) -> None:
    """Train one run in a child process; stop cleanly (checkpoint first) on SIGTERM/SIGINT.

    The driver starts workers with SIGINT and SIGTERM ignored (a disposition that survives the
    exec of the spawned interpreter), so a Ctrl-C that reaches the worker before its handlers
    exist does not end it with a traceback; the driver then asks it to stop with SIGTERM until
    it does.
    """
    stop = {"requested": False}

    def request_stop(signum, frame):  # noqa: ARG001
        stop["requested"] = True

    for s in STOP_SIGNALS:
        signal.signal(s, request_stop)
    if parent_pid is not None:
        die_with_parent(parent_pid)  # SIGTERM when the driver dies: checkpoint and exit
    _pin_threads()
    alive = (lambda: parent_alive(parent_pid)) if parent_pid is not None else (lambda: True)
    try:
        from safecl.train import train

        result = train(TrainConfig.from_dict(config), folder, resume=True, progress_bar=False,
                       should_stop=lambda: stop["requested"] or not alive())
        conn.send(("finished" if result.finished else "stopped", ""))
    except RunBusyError as exc:
        conn.send(("busy", str(exc)))
    except (SafeclError, NonFiniteLossError, ValueError) as exc:
        conn.send(("failed", str(exc)))
    except OSError as exc:
        conn.send(("failed", describe_os_error(exc)))
    except Exception as exc:  # reported to the driver, which keeps going with the other runs
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def _exit_description(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with status {code}"


def _collect(proc, conn, interrupted: bool) -> tuple[str, str]:
    """The outcome a finished worker sent, or what its death says when it sent nothing."""
    try:
        if conn.poll():
            return conn.recv()
    except (EOFError, OSError):
        pass
    finally:
        conn.close()
    if interrupted:  # e.g. Ctrl-C reached it while it started: nothing was trained
        return "stopped", f"worker {_exit_description(proc.exitcode)} while stopping"
    return "failed", (f"worker {_exit_description(proc.exitcode)} before reporting; the next grid "
                      "call resumes it from its last checkpoint")


def _start_worker(ctx, spec: RunSpec, folder: Path):
    """Start one worker that ignores the stop signals until it has its handlers (see _worker).

    The driver ignores them for the few milliseconds of the fork and exec; its own handlers are
    back before the worker's interpreter has even started.
    """
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_worker, args=(spec.config.to_dict(), str(folder), child, os.getpid()),
                       name=spec.name)
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in STOP_SIGNALS}
    try:
        proc.start()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        child.close()
    return proc, parent


def lock_results(results: Path) -> FolderLock:
    """The driver's lock on a results folder: one grid driver per folder at a time."""
    results.mkdir(parents=True, exist_ok=True)
    return FolderLock(results, GRID_LOCK_NAME, what="results folder of a grid").acquire()


def live_row(spec: RunSpec, folder: Path, state: str) -> dict:
    """State, epoch, steps/s and ETA of one run, read from its folder."""
    cfg = spec.config
    try:
        epoch = run_status(folder).get("epoch", 0)
    except (SafeclError, OSError):
        epoch = 0
    sps, eta = float("nan"), float("nan")
    progress = folder / "progress.csv"
    if progress.exists():
        try:
            df = pd.read_csv(progress, usecols=[C.EPOCH, C.TIME_TOTAL])
            if len(df):
                epoch = int(df[C.EPOCH].iloc[-1])
                per_epoch = df[C.TIME_TOTAL].tail(5).mean()
                sps = cfg.steps_per_epoch / per_epoch
                eta = per_epoch * (cfg.total_epochs - epoch)
        except (ValueError, KeyError, OSError, pd.errors.EmptyDataError):
            pass
    return {"run": spec.name, "state": state, "epoch": f"{epoch}/{cfg.total_epochs}",
            "steps/s": round(sps) if sps == sps else "", "ETA s": round(eta) if eta == eta else ""}


def _seconds_per_epoch(folder: Path, last: int = 20) -> float:
    """Mean wall seconds of the run's last ``last`` epochs (``Time/Total``); NaN if none."""
    try:
        df = pd.read_csv(folder / "progress.csv", usecols=[C.TIME_TOTAL])
    except (FileNotFoundError, ValueError, KeyError, OSError, pd.errors.EmptyDataError):
        return float("nan")
    return float(df[C.TIME_TOTAL].tail(last).mean()) if len(df) else float("nan")


def grid_status(specs: Sequence[RunSpec], results: str | Path, parallel: int) -> tuple[pd.DataFrame, str]:
    """What a grid has done, read from its run folders (nothing is run): one row per run (state,
    epochs done, the wall seconds per epoch of its last 20 epochs) and a summary line with the
    estimated time left.

    The estimate charges every missing epoch at the mean seconds per epoch measured on runs of
    the same robot and algorithm (else of the same robot, else of any run), and divides by
    ``parallel``, the runs the grid trains at once: the rate in the logs was measured under that
    sharing, so the two cancel for the default layout.
    """
    rows = []
    for spec in specs:
        folder = spec.folder(results)
        try:
            status = run_status(folder)
        except (SafeclError, OSError):
            status = {"state": "unreadable", "epoch": 0}
        epoch = int(status.get("epoch", 0) or 0)
        state = status.get("state", "missing")
        if state == "running":
            state = "partial"  # the grid is not asked whether it runs; the folder says how far
        rows.append({"run": spec.name, "group": spec.group, "robot": spec.config.robot,
                     "algo": spec.config.algo, "state": state, "epochs": epoch,
                     "of": spec.config.total_epochs,
                     "s/epoch": _seconds_per_epoch(folder) if epoch else float("nan")})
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


def format_status_table(rows: list[dict]) -> str:
    """The grid's live status rows (one per run, :func:`live_row`) as a text table."""
    return pd.DataFrame(rows).to_string(index=False) if rows else "(no runs)"


def run_local(
    specs: Sequence[RunSpec],
    results: str | Path,
    max_parallel: int | None = None,
    report: Callable[[str], None] | None = print,
    report_every: float = 30.0,
) -> list[RunOutcome]:
    """Run the specs in worker processes, at most ``max_parallel`` at once."""
    results = Path(results)
    max_parallel = max_parallel or os.cpu_count() or 1
    ctx = mp.get_context("spawn")
    lock = lock_results(results)
    try:
        return _run_local_locked(specs, results, max_parallel, ctx, report, report_every)
    finally:
        lock.release()


def _run_local_locked(specs: Sequence[RunSpec], results: Path, max_parallel: int, ctx,
                      report: Callable[[str], None] | None, report_every: float) -> list[RunOutcome]:
    outcomes: dict[int, RunOutcome] = {}
    pending = []
    for i, spec in enumerate(specs):
        folder = spec.folder(results)
        if is_finished_run(folder):
            outcomes[i] = RunOutcome(spec, folder, "cached")
        else:
            pending.append(i)
    running: dict[int, tuple] = {}
    interrupted = {"flag": False}

    def on_signal(signum, frame):  # noqa: ARG001
        interrupted["flag"] = True

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    last_report = 0.0
    try:
        while pending or running:
            while pending and len(running) < max_parallel and not interrupted["flag"]:
                i = pending.pop(0)
                running[i] = _start_worker(ctx, specs[i], specs[i].folder(results))
            if interrupted["flag"]:
                for proc, _ in running.values():
                    if proc.is_alive():
                        proc.terminate()  # SIGTERM: the worker checkpoints after this epoch
                pending.clear()
            for i, (proc, conn) in list(running.items()):
                if not proc.is_alive():
                    proc.join()
                    state, message = _collect(proc, conn, interrupted["flag"])
                    outcomes[i] = RunOutcome(specs[i], specs[i].folder(results), state, message)
                    del running[i]
            now = time.monotonic()
            if report is not None and (now - last_report >= report_every or not (pending or running)):
                rows = []
                for i, spec in enumerate(specs):
                    state = outcomes[i].state if i in outcomes else ("running" if i in running else "pending")
                    rows.append(live_row(spec, spec.folder(results), state))
                report(format_status_table(rows))
                last_report = now
            time.sleep(0.2)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    return [outcomes[i] for i in sorted(outcomes)]


def run_grid(
    specs: Sequence[RunSpec],
    results: str | Path,
    backend: str = "local",
    max_parallel: int | None = None,
    address: str | None = None,
    report: Callable[[str], None] | None = print,
    report_every: float = 30.0,
) -> list[RunOutcome]:
    """Run what is missing, resume what is half-done, skip what is finished."""
    if backend == "local":
        return run_local(specs, results, max_parallel, report, report_every)
    if backend == "ray":
        from safecl.experiments.ray_backend import run_ray

        return run_ray(specs, results, address=address, max_parallel=max_parallel, report=report,
                       report_every=report_every)
    raise ValueError(f"unknown backend {backend!r}; choose from {BACKENDS}")


def summarize(outcomes: Sequence[RunOutcome]) -> str:
    counts: dict[str, int] = {}
    for o in outcomes:
        counts[o.state] = counts.get(o.state, 0) + 1
    failed = [f"  {o.spec.name} ({o.state}): {o.message}" for o in outcomes
              if o.state in ("failed", "busy")]
    return ", ".join(f"{n} {state}" for state, n in sorted(counts.items())) + (
        "\n" + "\n".join(failed) if failed else "")

