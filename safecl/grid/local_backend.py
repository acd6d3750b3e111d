"""The local backend: one worker process per job, at most ``max_parallel`` at once.

A job is one run, or several runs that differ only in seed trained as one batch
(:func:`~safecl.training.seed_batch.train_seed_batch`). Each worker is a spawned interpreter
pinned to one torch thread, so jobs do not fight over cores, and trains with
``train(..., resume=True)`` into its run folder (or folders), holding each folder's lock
(:mod:`safecl.runfolder`). A worker that dies (killed, out of memory) is reported as failed and
the other runs go on. Workers die with the driver (SIGTERM through ``PR_SET_PDEATHSIG``, and a
parent check after every epoch), so a killed driver leaves no orphan writing into the results.
The loop that starts and collects them is :func:`safecl.grid.driver.drive`.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
from pathlib import Path
from typing import Callable, Sequence

from safecl._processes import die_with_parent, parent_alive
from safecl.config import TrainConfig
from safecl.grid.driver import STOP_SIGNALS, RunOutcome, drive, lock_results
from safecl.grid.specs import RunSpec
from safecl.runfolder import RunBusyError, SafeclError, describe_os_error
from safecl.training.train import NonFiniteLossError

POLL_SECONDS = 0.2
"""How long :meth:`LocalExecutor.wait` sleeps when no worker has ended."""


def _pin_threads() -> None:
    """One thread per run for torch and the BLAS libraries: parallelism comes from runs."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"


def _train_job(configs: list[dict], folders: list[str], should_stop) -> list[tuple[str, str]]:
    """Train one job, a run or a batch of seeds (:mod:`safecl.training.seed_batch`): its runs'
    outcomes ``(state, message)``."""
    cfgs = [TrainConfig.from_dict(config) for config in configs]
    if len(cfgs) == 1:
        from safecl.training.train import train

        result = train(cfgs[0], folders[0], resume=True, progress_bar=False, should_stop=should_stop)
        return [("finished" if result.finished else "stopped", "")]
    from safecl.training.seed_batch import train_seed_batch

    results = train_seed_batch(cfgs, folders, resume=True, progress_bar=False, should_stop=should_stop)
    return [("failed", r.failure) if r.failure else ("finished" if r.finished else "stopped", "")
            for r in results]


def _worker(configs: list[dict], folders: list[str], conn, parent_pid: int | None = None) -> None:
    """Train one job in a child process; stop cleanly (checkpoint first) on SIGTERM/SIGINT.

    The driver starts workers with SIGINT and SIGTERM ignored (a disposition that survives the
    exec of the spawned interpreter), so a Ctrl-C that reaches the worker before its handlers
    exist does not end it with a traceback; the driver then asks it to stop with SIGTERM until
    it does. Sends one outcome per run of the job.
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
    every = len(configs)
    try:
        outcomes = _train_job(configs, folders, lambda: stop["requested"] or not alive())
    except RunBusyError as exc:
        outcomes = [("busy", str(exc))] * every
    except (SafeclError, NonFiniteLossError, ValueError) as exc:
        outcomes = [("failed", str(exc))] * every
    except OSError as exc:
        outcomes = [("failed", describe_os_error(exc))] * every
    except Exception as exc:  # reported to the driver, which keeps going with the other runs
        outcomes = [("failed", f"{type(exc).__name__}: {exc}")] * every
    try:
        conn.send(outcomes)
    finally:
        conn.close()


def _exit_description(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with status {code}"


def _collect(proc, conn, interrupted: bool, runs: int) -> list[tuple[str, str]]:
    """The outcomes a finished worker sent (one per run of its job), or what its death says
    when it sent nothing."""
    try:
        if conn.poll():
            return conn.recv()
    except (EOFError, OSError):
        pass
    finally:
        conn.close()
    if interrupted:  # e.g. Ctrl-C reached it while it started: nothing was trained
        return [("stopped", f"worker {_exit_description(proc.exitcode)} while stopping")] * runs
    return [("failed", (f"worker {_exit_description(proc.exitcode)} before reporting; the next grid "
                        "call resumes it from its last checkpoint"))] * runs


def _start_worker(ctx, specs: Sequence[RunSpec], folders: Sequence[Path]):
    """Start one worker that ignores the stop signals until it has its handlers (see _worker).

    The driver ignores them for the few milliseconds of the fork and exec; its own handlers are
    back before the worker's interpreter has even started.
    """
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_worker, args=([spec.config.to_dict() for spec in specs],
                                             [str(folder) for folder in folders], child, os.getpid()),
                       name=" + ".join(spec.name for spec in specs))
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in STOP_SIGNALS}
    try:
        proc.start()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        child.close()
    return proc, parent


class LocalExecutor:
    """The :class:`~safecl.grid.driver.Executor` of worker processes on this machine."""

    def __init__(self, ctx=None) -> None:
        self.ctx = ctx or mp.get_context("spawn")
        self.workers: dict[tuple[int, ...], tuple] = {}  # job's keys -> (process, read end of its pipe)

    def start(self, keys: tuple[int, ...], specs: Sequence[RunSpec], folders: Sequence[Path]) -> None:
        self.workers[keys] = _start_worker(self.ctx, specs, folders)

    def wait(self, stopping: bool) -> list[tuple[int, str, str]]:
        ended = []
        for keys, (proc, conn) in list(self.workers.items()):
            if not proc.is_alive():
                proc.join()
                outcomes = _collect(proc, conn, stopping, len(keys))
                ended += [(key, *outcome) for key, outcome in zip(keys, outcomes)]
                del self.workers[keys]
        if not ended:
            time.sleep(POLL_SECONDS)
        return ended

    def stop(self) -> None:
        for proc, _ in self.workers.values():
            if proc.is_alive():
                proc.terminate()  # SIGTERM: the worker checkpoints after this epoch


def run_local(
    specs: Sequence[RunSpec],
    results: str | Path,
    max_parallel: int | None = None,
    report: Callable[[str], None] | None = print,
    report_every: float = 30.0,
    seeds_per_process: int = 1,
) -> list[RunOutcome]:
    """Run the specs in worker processes, at most ``max_parallel`` at once, runs that differ
    only in seed ``seeds_per_process`` to a worker (:func:`~safecl.grid.driver.seed_batches`)."""
    results = Path(results)
    max_parallel = max_parallel or os.cpu_count() or 1
    executor = LocalExecutor()
    lock = lock_results(results)
    try:
        return drive(specs, results, executor, max_parallel, report, report_every, seeds_per_process)
    finally:
        lock.release()
