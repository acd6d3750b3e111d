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


def die_with_parent(parent_pid: int, sig: int | None = None) -> None:
    """Have the OS send ``sig`` (default SIGTERM) to this process when its parent dies.

    Linux's ``prctl(PR_SET_PDEATHSIG)`` through ctypes; elsewhere nothing is set and the caller
    relies on :func:`parent_alive`. If the parent already died before the call (the race the
    prctl cannot see), the signal is sent at once.
    """
    import ctypes
    import os
    import signal
    import sys

    sig = signal.SIGTERM if sig is None else sig
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(sig), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if not parent_alive(parent_pid):
        os.kill(os.getpid(), sig)


def parent_alive(parent_pid: int) -> bool:
    """True while the process that started this one is still its parent (not re-parented)."""
    import os

    return os.getppid() == parent_pid


def helper_process_setup() -> None:
    """For a helper process (env stepper, critics): ignore Ctrl-C, which its owner handles, and
    die with the owner, so a killed run never leaves helpers behind."""
    import os
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(os.getppid(), signal.SIGKILL)
