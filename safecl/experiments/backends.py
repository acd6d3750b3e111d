"""Run a list of :class:`~safecl.experiments.grid.RunSpec` and report on them.

One small interface, :func:`run_grid`, with a backend per place the runs can go:

- ``local``: one worker process per run, at most ``max_parallel`` at once (default: the
  machine's cores), each pinned to one torch thread so runs do not fight over cores;
- ``ray``: each run a Ray task declaring one CPU (:mod:`safecl.experiments.ray_backend`).

Every run is ``train(..., resume=True)`` into its cache folder, so a finished run is skipped, a
half-finished one resumes from its checkpoint and a missing one starts. Interrupting the driver
(Ctrl-C or SIGTERM) asks every running worker to stop after its current epoch; each checkpoints
first, so the next call carries on where they stopped.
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

from safecl.config import TrainConfig
from safecl.experiments.grid import RunSpec
from safecl.train import run_status

BACKENDS = ("local", "ray")


@dataclass
class RunOutcome:
    spec: RunSpec
    folder: Path
    state: str
    """``finished``, ``stopped`` (interrupted, resumable), ``failed`` or ``cached``."""
    message: str = ""


def _pin_threads() -> None:
    """One thread per run for torch and the BLAS libraries: parallelism comes from runs."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"


def _worker(config: dict, folder: str, conn) -> None:
    """Train one run in a child process; stop cleanly (checkpoint first) on SIGTERM/SIGINT."""
    _pin_threads()
    stop = {"requested": False}

    def request_stop(signum, frame):  # noqa: ARG001
        stop["requested"] = True

    signal.signal(signal.SIGTERM, request_stop)
    signal.signal(signal.SIGINT, request_stop)
    from safecl.train import train

    try:
        result = train(TrainConfig.from_dict(config), folder, resume=True, progress_bar=False,
                       should_stop=lambda: stop["requested"])
        conn.send(("finished" if result.finished else "stopped", ""))
    except Exception as exc:  # reported to the driver, which keeps going with the other runs
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def live_row(spec: RunSpec, folder: Path, state: str) -> dict:
    """State, epoch, steps/s and ETA of one run, read from its folder."""
    cfg = spec.config
    epoch, sps, eta = run_status(folder).get("epoch", 0), float("nan"), float("nan")
    progress = folder / "progress.csv"
    if progress.exists():
        try:
            df = pd.read_csv(progress, usecols=["Train/Epoch", "Time/Total"])
            if len(df):
                epoch = int(df["Train/Epoch"].iloc[-1])
                per_epoch = df["Time/Total"].tail(5).mean()
                sps = cfg.steps_per_epoch / per_epoch
                eta = per_epoch * (cfg.total_epochs - epoch)
        except (ValueError, pd.errors.EmptyDataError):
            pass
    return {"run": spec.name, "state": state, "epoch": f"{epoch}/{cfg.total_epochs}",
            "steps/s": round(sps) if sps == sps else "", "ETA s": round(eta) if eta == eta else ""}


def format_table(rows: list[dict]) -> str:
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
    outcomes: dict[int, RunOutcome] = {}
    pending = []
    for i, spec in enumerate(specs):
        folder = spec.folder(results)
        if run_status(folder)["state"] == "finished":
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
                spec = specs[i]
                parent, child = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_worker, args=(spec.config.to_dict(), str(spec.folder(results)), child),
                                   name=spec.name)
                proc.start()
                child.close()
                running[i] = (proc, parent)
            if interrupted["flag"]:
                for proc, _ in running.values():
                    if proc.is_alive():
                        proc.terminate()  # SIGTERM: the worker checkpoints after this epoch
                pending.clear()
            for i, (proc, conn) in list(running.items()):
                if not proc.is_alive():
                    state, message = conn.recv() if conn.poll() else ("failed", f"worker exited with {proc.exitcode}")
                    outcomes[i] = RunOutcome(specs[i], specs[i].folder(results), state, message)
                    proc.join()
                    del running[i]
            now = time.monotonic()
            if report is not None and (now - last_report >= report_every or not (pending or running)):
                rows = []
                for i, spec in enumerate(specs):
                    state = outcomes[i].state if i in outcomes else ("running" if i in running else "pending")
                    rows.append(live_row(spec, spec.folder(results), state))
                report(format_table(rows))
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
    failed = [f"  {o.spec.name}: {o.message}" for o in outcomes if o.state == "failed"]
    return ", ".join(f"{n} {state}" for state, n in sorted(counts.items())) + (
        "\n" + "\n".join(failed) if failed else "")

