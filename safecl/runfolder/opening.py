"""Opening a run folder: the checks before a resume, and the repairs of stuck states.

Before a resume, :func:`open_run` checks

- ``config.json``: valid JSON, its fields make a config, and its stored ``config_hash`` matches
  those fields (an edited ``config.json`` is refused);
- the checkpoint: its checksum, and that its config hash is this run's (a checkpoint copied from
  another seed or another config is refused);
- ``status.json`` against the checkpoint: the status may lag the checkpoint (a crash between the
  two writes; repaired), never lead it (an older checkpoint put back; refused);
- ``progress.csv`` against the checkpoint: rows lost, cut mid-row, repeated or deleted are
  restored from the checkpoint's copy; rows past the checkpoint are dropped (they are recomputed
  identically).

Stuck states repair themselves: a folder holding only the start of a run (``checkpoints/`` or a
``.tmp`` file, no ``config.json``: killed or out of disk while being created) is started afresh,
and a run whose final checkpoint was written but not its final status is marked finished.

A format-1 checkpoint (:mod:`safecl.runfolder.checkpoint`) still resumes and its folder still
counts as cached; finished folders are only read, never rewritten. What a run folder may hold,
and ``--overwrite``'s deleting of it, are in :mod:`safecl.runfolder.contents`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from safecl.config import TrainConfig
from safecl.identity import LOGGING_FIELDS, SPEED_FIELDS, config_hash
from safecl.runfolder.checkpoint import CHECKPOINT_FORMAT, read_checkpoint, upgrade_legacy_checkpoint
from safecl.runfolder.contents import clear_run_folder, clear_run_skeleton
from safecl.runfolder.documents import read_run_config, run_status, write_status
from safecl.runfolder.errors import CorruptFileError, RunFolderError, _note
from safecl.runfolder.files import (
    CHECKPOINT_DIR,
    CONFIG_NAME,
    LAST_CHECKPOINT_NAME,
    LOCK_NAME,
    PROGRESS_NAME,
    atomic_write_text,
)
from safecl.runfolder.progress import read_log

@dataclass
class OpenedRun:
    """What :func:`open_run` found: a finished run, or where training starts."""

    finished: bool
    start_epoch: int = 0
    state: dict | None = None
    log_lines: list[str] = field(default_factory=list)
    """``progress.csv`` as it must read before the next epoch (header and ``start_epoch`` rows)."""


def _start_new(cfg: TrainConfig, out: Path, document: Callable[[TrainConfig], dict]) -> OpenedRun:
    atomic_write_text(out / CONFIG_NAME, json.dumps(document(cfg), indent=2))
    (out / CHECKPOINT_DIR).mkdir(exist_ok=True)
    return OpenedRun(finished=False)


@dataclass
class _Found:
    """What a run folder holds, verified against the config: the checkpoint (or None), the status
    and the log as read from disk, and whether the run is finished."""

    ckpt: object | None
    ckpt_path: Path
    status: dict
    disk_lines: list[str]
    disk_good: int
    finished: bool

    @property
    def ckpt_epoch(self) -> int:
        return self.ckpt.epoch if self.ckpt is not None else 0


def open_run(cfg: TrainConfig, out: Path, resume: bool, overwrite: bool,
             document: Callable[[TrainConfig], dict]) -> OpenedRun:
    """Check, repair and prepare the locked run folder ``out`` for ``cfg`` (see the module doc).

    Raises :class:`RunFolderError` (with the way out) when the folder must not be used, and
    :class:`CorruptFileError` naming the file that cannot be trusted.
    """
    clear_run_skeleton(out)  # killed (or out of disk) while the folder was being created
    entries = [e for e in out.iterdir() if e.name != LOCK_NAME]
    if entries and overwrite:
        clear_run_folder(out)
        entries = []
    if not entries:
        return _start_new(cfg, out, document)
    found = _verify(cfg, out)
    if not resume:
        if found.finished:
            raise RunFolderError(f"{out} holds a finished run; use --overwrite to replace it")
        raise RunFolderError(
            f"{out} holds an unfinished run of this config (epoch {found.ckpt_epoch}); use --resume "
            "to continue it or --overwrite to start again")
    return _repair(cfg, out, found)


def _verify(cfg: TrainConfig, out: Path) -> _Found:
    """Read what ``out`` holds and refuse what cannot be this run, or cannot be trusted."""
    if not (out / CONFIG_NAME).exists():
        raise RunFolderError(f"{out} is not empty and holds no run (no config.json); choose another --out")
    existing = read_run_config(out)
    diff = sorted(k for k, v in cfg.to_dict().items() if existing.to_dict().get(k) != v)
    # speed fields may differ (same maths), and so may the logging ones (outputs added)
    if any(k not in SPEED_FIELDS and k not in LOGGING_FIELDS for k in diff):
        raise RunFolderError(
            f"{out} holds a different run (fields differ: {diff}); use --overwrite to replace it")
    total, key = cfg.total_epochs, config_hash(cfg)
    ckpt_path = out / CHECKPOINT_DIR / LAST_CHECKPOINT_NAME
    ckpt = read_checkpoint(ckpt_path) if ckpt_path.exists() else None
    if ckpt is not None and ckpt.state.get("config_hash") != key:
        raise RunFolderError(
            f"{ckpt_path} belongs to another run (config hash {ckpt.state.get('config_hash')}, this "
            f"run's is {key}); put back this run's checkpoint or start again with --overwrite")
    if ckpt is not None and not 0 < ckpt.epoch <= total:
        raise CorruptFileError(ckpt_path, f"is at epoch {ckpt.epoch}, outside 1..{total}",
                               "start again with --overwrite")
    try:
        status = run_status(out)
    except CorruptFileError as exc:
        if ckpt is None:
            raise
        _note(f"{exc}; rebuilt it from the checkpoint")
        status = {"state": "missing", "epoch": 0}
    ckpt_epoch = ckpt.epoch if ckpt is not None else 0
    if status["epoch"] > ckpt_epoch and not (ckpt is None and status["state"] == "finished"):
        where = f"the checkpoint is at epoch {ckpt_epoch}" if ckpt else f"{ckpt_path} is missing"
        raise RunFolderError(
            f"{out}: status.json says epoch {status['epoch']} but {where}; put back the run's "
            "checkpoint or start again with --overwrite")

    log_path = out / PROGRESS_NAME
    try:
        disk_lines, disk_good = read_log(log_path)
    except CorruptFileError:
        if ckpt is None or ckpt.log_text is None:
            raise
        disk_lines, disk_good = [], 0  # garbage: restored from the checkpoint's copy
    finished = ckpt_epoch == total
    if ckpt is None and status["state"] == "finished":
        # a finished run whose checkpoint is gone (e.g. the committed results): its log is the run
        if disk_good != total:
            raise RunFolderError(
                f"{out}: status.json says finished but {log_path} has {disk_good} of {total} rows and "
                "there is no checkpoint to restore them from; start again with --overwrite")
        finished = True
    return _Found(ckpt, ckpt_path, status, disk_lines, disk_good, finished)


def _repair(cfg: TrainConfig, out: Path, found: _Found) -> OpenedRun:
    """For a resume: bring the log and the status in line with the checkpoint, then say where
    training starts."""
    total, ckpt, ckpt_epoch, finished = cfg.total_epochs, found.ckpt, found.ckpt_epoch, found.finished
    log_path = out / PROGRESS_NAME
    if ckpt is None:
        log_lines = found.disk_lines if finished else []
    elif ckpt.log_text is not None:
        log_lines = ckpt.log_text.splitlines(keepends=True)
        if found.disk_lines[: ckpt_epoch + 1] != log_lines:
            _note(f"{log_path} did not match the checkpoint (it had {found.disk_good} good rows, the "
                  f"checkpoint is at epoch {ckpt_epoch}); restored its rows from the checkpoint")
    elif found.disk_good < ckpt_epoch:
        raise RunFolderError(
            f"{log_path} has {found.disk_good} complete rows but the checkpoint is at epoch {ckpt_epoch} "
            "and, written before checkpoints kept a copy of the log, cannot restore them; start "
            "again with --overwrite")
    else:
        log_lines = found.disk_lines[: ckpt_epoch + 1]
        ckpt = upgrade_legacy_checkpoint(ckpt, log_lines)
        _note(f"upgraded {found.ckpt_path} to checkpoint format {CHECKPOINT_FORMAT} "
              "(checksummed, with a copy of the log)")
    if ckpt is not None:
        state = found.status["state"]
        want = "finished" if finished else ("failed" if state == "failed" else "running")
        if state != want or found.status["epoch"] != ckpt_epoch:
            # the checkpoint was written, the status after it was not (or was damaged)
            write_status(out, want, ckpt_epoch, total)
            if finished:
                _note(f"{out}: the final checkpoint was written but not the final status; "
                      "marked finished")
    if finished:
        if found.disk_lines != log_lines:
            atomic_write_text(log_path, "".join(log_lines))
        return OpenedRun(finished=True, start_epoch=total, log_lines=log_lines)
    (out / CHECKPOINT_DIR).mkdir(exist_ok=True)  # killed between config.json and this folder
    return OpenedRun(finished=False, start_epoch=ckpt_epoch,
                     state=ckpt.state if ckpt is not None else None, log_lines=log_lines)


def is_finished_run(run_dir: str | Path) -> bool:
    """Whether a run folder is a finished run the grid may reuse as cached.

    Its status says finished and its ``progress.csv`` holds every epoch, in order; anything else
    (a damaged log, an unreadable status) is not cached, so the grid resumes it and the resume
    repairs it or says what is wrong.
    """
    try:
        status = run_status(run_dir)
    except (CorruptFileError, OSError):
        return False
    if status["state"] != "finished":
        return False
    try:
        lines, good = read_log(Path(run_dir) / PROGRESS_NAME)
    except (CorruptFileError, OSError):
        return False
    total = status.get("total_epochs", status["epoch"])
    return good == total == status["epoch"] and len(lines) == total + 1
