"""Run folders that cannot be corrupted: one writer, verified checkpoints, self-repairing states.

A run folder (see :mod:`safecl.training.train`) holds ``config.json``, ``status.json``, ``progress.csv``
and ``checkpoints/last.pt``. What guarantees it keeps, and how, is told beside the code that keeps
it:

- :mod:`.files`: one writer at a time (an ``flock`` the OS drops with its process) and atomic
  writes, so a crash never leaves a stale lock or a half-written file;
- :mod:`.checkpoint`: the checkpoint codec (format 2: the state with its SHA-256 and a copy of the
  log; format 1 still read and upgraded);
- :mod:`.opening`: :func:`open_run`, the checks a resume makes (config hash, checksum, status and
  log against the checkpoint) and the repairs of stuck states; :func:`is_finished_run`, what a
  grid may reuse;
- :mod:`.contents`: what a run folder may hold, and ``--overwrite``'s deleting of a run and
  nothing else;
- :mod:`.progress`: ``progress.csv`` (:class:`ProgressLog`) and how much of a log is sound;
- :mod:`.documents`: ``config.json`` (:func:`run_config_document`) and ``status.json``
  (:func:`write_status`, :func:`run_status`, and the machines a run trained on, one
  :func:`new_sitting` per start or resume: :func:`run_sittings`);
- :mod:`.errors`: the failures, each one line on the command line;
- :mod:`.folder`: :class:`RunFolder`, a folder's paths (its file names, from :mod:`.files`) and
  what its files hold, read when asked.

Every public name is importable from ``safecl.runfolder`` itself; the submodules are how the code
is read, not how it is imported.
"""

from __future__ import annotations

from safecl.runfolder.checkpoint import (
    CHECKPOINT_FORMAT,
    Checkpoint,
    arrays_to_tensors,
    encode_checkpoint,
    kept_checkpoint_path,
    read_checkpoint,
    tensors_to_arrays,
    upgrade_legacy_checkpoint,
)
from safecl.runfolder.documents import (
    config_from_document,
    is_run_document,
    load_run_config,
    new_sitting,
    read_run_config,
    run_config_document,
    run_sittings,
    run_status,
    sittings_before,
    this_machine,
    write_status,
)
from safecl.runfolder.errors import (
    CorruptFileError,
    RunBusyError,
    RunFolderError,
    SafeclError,
    describe_os_error,
)
from safecl.runfolder.files import (
    CHECKPOINT_DIR,
    CONFIG_NAME,
    GRID_LOCK_NAME,
    LAST_CHECKPOINT_NAME,
    LOCK_NAME,
    POLICY_DIR,
    PROGRESS_NAME,
    STAGED_CHECKPOINT_NAME,
    STATUS_NAME,
    TENSORBOARD_DIR,
    FolderLock,
    atomic_write_bytes,
    atomic_write_text,
    check_out_path,
    lock_run_folder,
    read_json_object,
)
from safecl.runfolder.contents import (
    RUN_ENTRIES,
    RUN_SUBFOLDERS,
    clear_run_folder,
    clear_run_skeleton,
    is_run_skeleton,
)
from safecl.runfolder.staging import (
    commit_staged_checkpoints,
    settle_staged_checkpoints,
    stage_checkpoint,
    staged_checkpoint_path,
)
from safecl.runfolder.opening import OpenedRun, is_finished_run, open_run
from safecl.runfolder.progress import EPOCH_COLUMN, ProgressLog, read_log, read_progress_frame, split_log
from safecl.runfolder.folder import RunFolder

__all__ = [
    "CHECKPOINT_DIR", "CHECKPOINT_FORMAT", "CONFIG_NAME", "EPOCH_COLUMN", "GRID_LOCK_NAME",
    "LAST_CHECKPOINT_NAME", "LOCK_NAME", "POLICY_DIR", "PROGRESS_NAME", "RUN_ENTRIES",
    "RUN_SUBFOLDERS", "STAGED_CHECKPOINT_NAME", "STATUS_NAME", "TENSORBOARD_DIR", "Checkpoint", "CorruptFileError",
    "FolderLock", "OpenedRun", "ProgressLog", "RunBusyError", "RunFolder", "RunFolderError",
    "SafeclError", "arrays_to_tensors", "atomic_write_bytes",
    "atomic_write_text", "check_out_path", "clear_run_folder", "clear_run_skeleton",
    "commit_staged_checkpoints",
    "config_from_document", "describe_os_error", "encode_checkpoint", "is_finished_run",
    "is_run_document", "is_run_skeleton", "kept_checkpoint_path", "load_run_config",
    "lock_run_folder", "new_sitting", "open_run",
    "read_checkpoint", "read_json_object", "read_log", "read_progress_frame", "read_run_config",
    "run_config_document", "run_sittings", "run_status", "settle_staged_checkpoints",
    "sittings_before", "split_log", "stage_checkpoint", "staged_checkpoint_path",
    "tensors_to_arrays", "this_machine", "upgrade_legacy_checkpoint", "write_status",
]
