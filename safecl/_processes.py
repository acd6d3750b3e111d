"""Helper processes (environment workers, the critics' process, raw-rate workers) end one way."""

from __future__ import annotations

from typing import Any


def join_or_terminate(proc: Any, timeout: float = 5.0) -> None:
    """Wait up to ``timeout`` seconds for ``proc`` (a ``multiprocessing`` process) to exit after
    it was asked to, then terminate it and reap it, so that no helper outlives its owner."""
    proc.join(timeout=timeout)
    if proc.is_alive():
        proc.terminate()
        proc.join()
