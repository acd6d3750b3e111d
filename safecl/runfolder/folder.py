"""A run folder as a value: where its files are, and what they hold, read when asked.

:class:`RunFolder` joins the file names of :mod:`safecl.runfolder.files` to a folder's path and
reads its files through the readers of this package (:mod:`.documents`, :mod:`.progress`,
:mod:`.checkpoint`), so every part of the code base finds and parses a run folder the same way,
and fails the same way: one :class:`~safecl.runfolder.CorruptFileError` naming the file.

Nothing is read when the value is made, and nothing is kept: each call reads the file as it is
now (a run being trained changes under its readers).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from safecl.runfolder.checkpoint import Checkpoint, kept_checkpoint_path, read_checkpoint
from safecl.runfolder.documents import load_run_config, read_run_config, run_status
from safecl.runfolder.files import (
    CHECKPOINT_DIR,
    CONFIG_NAME,
    LAST_CHECKPOINT_NAME,
    POLICY_DIR,
    PROGRESS_NAME,
    STATUS_NAME,
    read_json_object,
)
from safecl.runfolder.opening import is_finished_run
from safecl.runfolder.progress import read_log, read_progress_frame

if TYPE_CHECKING:
    import pandas as pd

    from safecl.config import TrainConfig


@dataclass(frozen=True)
class RunFolder:
    """The run folder at ``path`` (it need not exist yet)."""

    path: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))

    # --- where its files are --------------------------------------------------------------------

    @property
    def config_path(self) -> Path:
        """``config.json``: the run's config and where it ran."""
        return self.path / CONFIG_NAME

    @property
    def status_path(self) -> Path:
        """``status.json``: how far the run got."""
        return self.path / STATUS_NAME

    @property
    def progress_path(self) -> Path:
        """``progress.csv``: one row per epoch."""
        return self.path / PROGRESS_NAME

    @property
    def checkpoints_dir(self) -> Path:
        """``checkpoints/``."""
        return self.path / CHECKPOINT_DIR

    @property
    def checkpoint_path(self) -> Path:
        """``checkpoints/last.pt``: the checkpoint a resume starts from."""
        return self.checkpoints_dir / LAST_CHECKPOINT_NAME

    @property
    def policies_dir(self) -> Path:
        """``policies/``: the run's policy snapshots."""
        return self.path / POLICY_DIR

    def kept_checkpoint_path(self, epoch: int) -> Path:
        """``checkpoints/epoch<k>.pt``, the checkpoint of ``epoch`` kept past later ones."""
        return kept_checkpoint_path(self.path, epoch)

    # --- what they hold -------------------------------------------------------------------------

    def document(self) -> dict[str, Any]:
        """``config.json`` as written: the config's fields and its annotations (hash, versions,
        commit, ``forked_from``...)."""
        return read_json_object(self.config_path)

    def config(self, verify: bool = False) -> "TrainConfig":
        """The run's :class:`~safecl.config.TrainConfig`; ``verify``: after checking that
        ``config.json`` was not edited by hand (its stored hash)."""
        return read_run_config(self.path) if verify else load_run_config(self.path)

    def status(self) -> dict[str, Any]:
        """``status.json`` (:func:`~safecl.runfolder.run_status`: ``{"state": "missing", "epoch":
        0}`` when absent)."""
        return run_status(self.path)

    def progress(self, columns: Sequence[str] | None = None) -> "pd.DataFrame":
        """``progress.csv`` as a DataFrame (``columns``: only those), by
        :func:`~safecl.runfolder.progress.read_progress_frame`."""
        return read_progress_frame(self.progress_path, columns)

    def log(self) -> tuple[list[str], int]:
        """``progress.csv``'s lines and how many of its rows are complete and in order
        (:func:`~safecl.runfolder.read_log`; no lines when it is missing)."""
        return read_log(self.progress_path)

    def checkpoint(self) -> Checkpoint:
        """``checkpoints/last.pt``, verified (:func:`~safecl.runfolder.read_checkpoint`)."""
        return read_checkpoint(self.checkpoint_path)

    def is_finished(self) -> bool:
        """Whether it holds a finished run a grid may reuse (:func:`~safecl.runfolder.is_finished_run`)."""
        return is_finished_run(self.path)
