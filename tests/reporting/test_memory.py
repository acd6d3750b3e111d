"""The memory sampler counts the descendants of the process, not only the process itself (a run's
environment workers hold much of its memory), and never reports less than the process's own peak."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from safecl.reporting.memory import MemorySampler, _descendants, _pss_kb, _status_kb

linux_only = pytest.mark.skipif(not Path("/proc/self/smaps_rollup").exists(),
                                reason="reads /proc (Linux)")
CHILD_MB = 200
# a child that fills CHILD_MB of private memory, says so, and holds it until its stdin closes
HOLDER = (f"import sys; block = b'x' * ({CHILD_MB} << 20); print('ready', flush=True); "
          "sys.stdin.read()")


def _start_holder() -> subprocess.Popen:
    child = subprocess.Popen([sys.executable, "-c", HOLDER], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready"
    return child


def _stop(child: subprocess.Popen) -> None:
    child.stdin.close()
    child.wait(timeout=30)


@linux_only
def test_descendants_include_a_child_process():
    child = _start_holder()
    try:
        assert child.pid in _descendants(os.getpid())
    finally:
        _stop(child)
    assert os.getpid() not in _descendants(os.getpid())


@linux_only
def test_the_peaks_include_a_childs_memory():
    child = _start_holder()
    try:
        # this process's own memory moves a little while the suite runs: take the smaller of
        # its readings just before and just after the sample
        before = _status_kb(os.getpid(), "VmRSS"), _pss_kb(os.getpid())
        with MemorySampler(interval=0.02) as sampler:  # entering takes a first sample
            pass
        after = _status_kb(os.getpid(), "VmRSS"), _pss_kb(os.getpid())
        own_rss_kb, own_pss_kb = min(before[0], after[0]), min(before[1], after[1])
    finally:
        _stop(child)
    child_kb = (CHILD_MB - 50) * 1024  # the child's block, less a margin
    assert sampler.peak_rss_kb >= own_rss_kb + child_kb
    assert sampler.peak_pss_kb >= own_pss_kb + child_kb  # private pages count in full in PSS
    assert sampler.peak_pss_kb <= sampler.peak_rss_kb  # PSS splits shared pages, RSS does not


def test_the_peaks_are_at_least_the_processs_own_peak():
    sampler = MemorySampler()  # never entered: no samples, as where /proc is missing
    own_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    assert sampler.peak_rss_mb >= own_mb and sampler.peak_pss_mb >= own_mb
    with MemorySampler() as entered:
        pass
    assert entered.peak_rss_mb >= own_mb and entered.peak_pss_mb >= own_mb
