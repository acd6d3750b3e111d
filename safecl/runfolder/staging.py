"""Checkpoints that several runs write together: staged first, then all committed.

A batch of seeds (:mod:`safecl.training.seed_batch`) resumes together only if its runs'
checkpoints are of one epoch, yet a process killed while it writes S checkpoints one after
another would leave some at the new epoch and some at the last. So a batch writes them in two
phases: each run's checkpoint goes to :data:`~safecl.runfolder.files.STAGED_CHECKPOINT_NAME`
beside its ``last.pt`` (:func:`stage_checkpoint`, atomic), and only when every run's is staged are
they renamed over ``last.pt`` (:func:`commit_staged_checkpoints`). Before the batch opens its
folders again, :func:`settle_staged_checkpoints` finishes what a kill interrupted: if a run
already holds a checkpoint of the staged epoch (the renames had begun), the other staged ones
are committed; else (the staging had not finished) they are deleted, and every run resumes from
the checkpoint it had.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

from safecl.runfolder.checkpoint import read_checkpoint
from safecl.runfolder.errors import CorruptFileError
from safecl.runfolder.files import CHECKPOINT_DIR, LAST_CHECKPOINT_NAME, STAGED_CHECKPOINT_NAME, atomic_write_bytes


def staged_checkpoint_path(run_dir: str | Path) -> Path:
    """``checkpoints/last.pt.next``: a checkpoint written and not yet committed."""
    return Path(run_dir) / CHECKPOINT_DIR / STAGED_CHECKPOINT_NAME


def stage_checkpoint(run_dir: str | Path, data: bytes) -> None:
    """Phase one: write a run's encoded checkpoint beside its ``last.pt`` (atomically)."""
    atomic_write_bytes(staged_checkpoint_path(run_dir), data)


def commit_staged_checkpoints(run_dirs: Sequence[str | Path]) -> None:
    """Phase two: every run's staged checkpoint becomes its ``last.pt``."""
    for run_dir in run_dirs:
        os.replace(staged_checkpoint_path(run_dir), Path(run_dir) / CHECKPOINT_DIR / LAST_CHECKPOINT_NAME)


def _epoch(path: Path) -> int | None:
    try:
        return read_checkpoint(path).epoch if path.exists() else None
    except CorruptFileError:
        return None


def settle_staged_checkpoints(run_dirs: Sequence[str | Path]) -> None:
    """Finish or undo a commit that a kill interrupted (see the module docstring); a no-op where
    no run holds a staged checkpoint."""
    staged = {Path(d): staged_checkpoint_path(d) for d in run_dirs}
    staged = {d: p for d, p in staged.items() if p.exists()}
    if not staged:
        return
    epochs = {d: _epoch(p) for d, p in staged.items()}
    target = max((e for e in epochs.values() if e is not None), default=None)
    begun = target is not None and any(
        d not in staged and _epoch(Path(d) / CHECKPOINT_DIR / LAST_CHECKPOINT_NAME) == target
        for d in map(Path, run_dirs))
    for d, path in staged.items():
        if begun and epochs[d] == target:
            os.replace(path, d / CHECKPOINT_DIR / LAST_CHECKPOINT_NAME)
        else:
            path.unlink()
