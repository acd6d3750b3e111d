"""The Ray backend: each job (a run, or a batch of seeds) is a Ray task declaring one CPU, retried
from its checkpoints.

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

from pathlib import Path
from typing import Callable, Sequence

from safecl.grid.driver import RunOutcome, drive, lock_results
from safecl.grid.specs import RunSpec

STOP_FILE = ".stop-requested"
WAIT_SECONDS = 1.0
"""How long :meth:`RayExecutor.wait` waits for a task to end."""
INSTALL_HINT = "the ray backend needs Ray: pip install 'safecl[ray]' (or pip install -r requirements-ray.txt)"


def _train_task(configs: list[dict], folders: list[str], stop_file: str) -> list[tuple[str, str]]:
    """Body of the Ray task: train one job (a run or a batch of seeds), resuming, until finished
    or asked to stop; one outcome per run."""
    import os

    import torch

    from safecl.grid.local_backend import _train_job

    os.environ["OMP_NUM_THREADS"] = "1"
    torch.set_num_threads(1)
    from safecl.runfolder import RunBusyError

    try:
        return _train_job(configs, folders, lambda: Path(stop_file).exists())
    except RunBusyError as exc:  # another process writes this run: not a failure to retry
        return [("busy", str(exc))] * len(configs)


def run_ray(
    specs: Sequence[RunSpec],
    results: str | Path,
    address: str | None = None,
    max_parallel: int | None = None,
    report: Callable[[str], None] | None = print,
    report_every: float = 30.0,
    max_retries: int = 5,
    seeds_per_process: int = 1,
) -> list[RunOutcome]:
    """Submit every unfinished job (a run, or ``seeds_per_process`` runs that differ only in
    seed) as a Ray task; wait, reporting a live table."""
    try:
        import ray
    except ImportError:
        raise ValueError(INSTALL_HINT) from None

    results = Path(results).resolve()
    lock = lock_results(results)  # one driver per results folder
    try:
        executor = RayExecutor(ray, results, address, max_retries)
        try:
            return drive(specs, results, executor, max_parallel, report, report_every,
                         seeds_per_process)
        finally:
            executor.close()
    finally:
        lock.release()


class RayExecutor:
    """The :class:`~safecl.grid.driver.Executor` of Ray tasks, one CPU each.

    Connects to ``address`` (or starts a local Ray) unless Ray is already initialised, and
    shuts down in :meth:`close` only what it started. Stopping writes the stop file every task
    polls.
    """

    def __init__(self, ray, results: Path, address: str | None, max_retries: int) -> None:
        self.ray = ray
        self.stop_file = results / STOP_FILE
        self.stop_file.unlink(missing_ok=True)
        self.started_here = not ray.is_initialized()
        if self.started_here:
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     configure_logging=False)
        self.remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(_train_task)
        self.refs: dict = {}  # Ray object ref -> its job's keys

    def start(self, keys: tuple[int, ...], specs: Sequence[RunSpec], folders: Sequence[Path]) -> None:
        ref = self.remote.remote([spec.config.to_dict() for spec in specs],
                                 [str(folder) for folder in folders], str(self.stop_file))
        self.refs[ref] = keys

    def wait(self, stopping: bool) -> list[tuple[int, str, str]]:  # noqa: ARG002
        ready, _ = self.ray.wait(list(self.refs), num_returns=1, timeout=WAIT_SECONDS)
        ended = []
        for ref in ready:
            keys = self.refs.pop(ref)
            try:
                outcomes = self.ray.get(ref)
            except Exception as exc:  # the task failed for good (after its retries)
                outcomes = [("failed", f"{type(exc).__name__}: {exc}")] * len(keys)
            ended += [(key, *outcome) for key, outcome in zip(keys, outcomes)]
        return ended

    def stop(self) -> None:
        self.stop_file.touch()

    def close(self) -> None:
        self.stop_file.unlink(missing_ok=True)
        if self.started_here:
            self.ray.shutdown()
