"""The peak memory of this process and all its descendants, sampled by a background thread.

A training run is several processes (the trainer, its environment workers, the critics' process,
compilers while they run), so its memory is not the trainer's own ``ru_maxrss``: a
:class:`MemorySampler` reads, every few tenths of a second, the resident set (RSS) and the
proportional set size (PSS) of the process and every descendant from ``/proc`` and keeps the
peak of each sum. RSS counts a shared page (the PyTorch libraries every process maps) once per
process that maps it, so the summed RSS overstates what the run holds; PSS splits each shared
page between its users, so the summed PSS is the memory the run holds at once, the figure that
decides whether it fits a machine. ``safecl bench`` (:mod:`safecl.reporting.bench`) reports both.
"""

from __future__ import annotations

import os
import resource
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


def _status_kb(pid: int, key: str) -> int:
    """The kB value of ``key`` (such as ``VmRSS``) in ``/proc/<pid>/status``; 0 if unreadable
    (the process has exited, or this is not Linux)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _pss_kb(pid: int) -> int:
    """The proportional set size of ``pid`` in kB, from ``/proc/<pid>/smaps_rollup``; 0 if
    unreadable."""
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _descendants(pid: int) -> list[int]:
    """The ids of every process below ``pid`` (children, their children, ...), from the parent
    ids in ``/proc/*/stat``; processes that exit while it reads are skipped."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


@dataclass
class MemorySampler:
    """Samples, every ``interval`` seconds, the memory of this process and all its descendants
    (environment workers, the critics' process, compilers while they run).

    - :attr:`peak_rss_mb`: the peak over samples of the summed resident sets. Shared pages (the
      PyTorch libraries two processes map) count once per process, so this is an upper bound of
      the memory the run holds at once.
    - :attr:`peak_pss_mb`: the same with proportional set sizes (shared pages split between their
      users): the memory the run holds at once.

    Both are at least this process's own peak (``ru_maxrss``). Linux only (``/proc``); elsewhere
    both are that peak.
    """

    interval: float = 0.25
    peak_rss_kb: int = 0
    peak_pss_kb: int = 0
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def _sample(self) -> None:
        pids = [os.getpid(), *_descendants(os.getpid())]
        self.peak_rss_kb = max(self.peak_rss_kb, sum(_status_kb(p, "VmRSS") for p in pids))
        self.peak_pss_kb = max(self.peak_pss_kb, sum(_pss_kb(p) for p in pids))

    def _loop(self) -> None:
        while not self._stop.wait(self.interval):
            self._sample()

    def __enter__(self) -> "MemorySampler":
        if Path("/proc/self/status").exists():
            self._sample()
            self._thread = threading.Thread(target=self._loop, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()

    @property
    def peak_rss_mb(self) -> float:
        own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return max(self.peak_rss_kb, own) / 1024

    @property
    def peak_pss_mb(self) -> float:
        own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return max(self.peak_pss_kb, own) / 1024
