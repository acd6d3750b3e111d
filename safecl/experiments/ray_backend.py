"""The Ray backend: each run is a Ray task declaring one CPU, retried from its checkpoint.

Storage: runs write their folders straight into the results folder, which must be a path every
node sees (NFS, a cluster file system, or one machine). This keeps the run folder the single
source of truth: a task that dies with its node is retried by Ray (``max_retries``) and the retry
resumes from the run's last checkpoint, exactly as a local ``--resume`` would. A cluster without
shared storage should mount one (e.g. an NFS export of the head node) rather than stream logs:
checkpoints, not only logs, are what a retry needs.

Stopping: the driver writes ``<results>/.stop-requested`` on Ctrl-C or SIGTERM; every running
task polls it after each epoch, checkpoints and returns, and the next ``safecl grid`` carries on.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Callable, Sequence

from safecl.config import TrainConfig
from safecl.experiments.backends import RunOutcome, format_status_table, live_row, lock_results
from safecl.experiments.grid import RunSpec
from safecl.runfolder import is_finished_run

STOP_FILE = ".stop-requested"
INSTALL_HINT = "the ray backend needs Ray: pip install 'safecl[ray]' (or pip install -r requirements-ray.txt)"


def _train_task(config: dict, folder: str, stop_file: str) -> tuple[str, str]:
    """Body of the Ray task: train (resuming) until finished or asked to stop."""
    import os

    import torch

    from safecl.train import train

    os.environ["OMP_NUM_THREADS"] = "1"
    torch.set_num_threads(1)
    from safecl.runfolder import RunBusyError

    try:
        result = train(TrainConfig.from_dict(config), folder, resume=True, progress_bar=False,
                       should_stop=lambda: Path(stop_file).exists())
    except RunBusyError as exc:  # another process writes this run: not a failure to retry
        return ("busy", str(exc))
    return ("finished" if result.finished else "stopped", "")


def run_ray(
    specs: Sequence[RunSpec],
    results: str | Path,
    address: str | None = None,
    max_parallel: int | None = None,
    report: Callable[[str], None] | None = print,
    report_every: float = 30.0,
    max_retries: int = 5,
) -> list[RunOutcome]:
    """Submit every unfinished spec as a Ray task; wait, reporting a live table."""
    try:
        import ray
    except ImportError:
        raise ValueError(INSTALL_HINT) from None

    results = Path(results).resolve()
    lock = lock_results(results)  # one driver per results folder
    try:
        return _run_ray_locked(ray, specs, results, address, max_parallel, report, report_every,
                               max_retries)
    finally:
        lock.release()


def _run_ray_locked(ray, specs: Sequence[RunSpec], results: Path, address: str | None,
                    max_parallel: int | None, report: Callable[[str], None] | None,
                    report_every: float, max_retries: int) -> list[RunOutcome]:
    stop_file = results / STOP_FILE
    stop_file.unlink(missing_ok=True)
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 configure_logging=False)
    remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(_train_task)

    outcomes: dict[int, RunOutcome] = {}
    todo: list[int] = []
    for i, spec in enumerate(specs):
        if is_finished_run(spec.folder(results)):
            outcomes[i] = RunOutcome(spec, spec.folder(results), "cached")
        else:
            todo.append(i)
    refs: dict = {}
    interrupted = {"flag": False}

    def on_signal(signum, frame):  # noqa: ARG001
        interrupted["flag"] = True
        stop_file.touch()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    limit = max_parallel or len(todo) or 1
    last_report = 0.0
    try:
        while todo or refs:
            while todo and len(refs) < limit and not interrupted["flag"]:
                i = todo.pop(0)
                ref = remote.remote(specs[i].config.to_dict(), str(specs[i].folder(results)), str(stop_file))
                refs[ref] = i
            if interrupted["flag"]:
                todo.clear()
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=1.0) if refs else ([], [])
            for ref in ready:
                i = refs.pop(ref)
                try:
                    state, message = ray.get(ref)
                except Exception as exc:  # the task failed for good (after its retries)
                    state, message = "failed", f"{type(exc).__name__}: {exc}"
                outcomes[i] = RunOutcome(specs[i], specs[i].folder(results), state, message)
            now = time.monotonic()
            if report is not None and (now - last_report >= report_every or not (todo or refs)):
                running = set(refs.values())
                rows = [live_row(spec, spec.folder(results),
                                 outcomes[i].state if i in outcomes else ("running" if i in running else "pending"))
                        for i, spec in enumerate(specs)]
                report(format_status_table(rows))
                last_report = now
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        stop_file.unlink(missing_ok=True)
        if started_here:
            ray.shutdown()
    return [outcomes[i] for i in sorted(outcomes)]
