"""One writer per folder, and writes that never leave a half-written file.

A run folder (see :mod:`safecl.training.train`) is written by exactly one process at a time. The writer
holds an exclusive ``fcntl.flock`` on ``<run>/.lock`` for as long as it trains; the OS drops the
lock when the process dies, however it dies, so a crash never leaves a stale lock behind. A second
writer (another ``safecl train``, ``--resume``, ``--overwrite`` or a grid worker) fails at once
with :class:`~safecl.runfolder.RunBusyError` naming the holder's pid. A grid driver likewise locks
its results folder (``<results>/.grid.lock``).

The names of a run folder's files are defined here, once (:data:`CONFIG_NAME`,
:data:`STATUS_NAME`, :data:`PROGRESS_NAME`, :data:`CHECKPOINT_DIR` and :data:`LAST_CHECKPOINT_NAME`,
:data:`POLICY_DIR`, :data:`TENSORBOARD_DIR`, the locks); :class:`~safecl.runfolder.RunFolder`
joins them to a folder's path.

Every file the folder holds besides ``progress.csv`` is replaced whole (:func:`atomic_write_bytes`:
a fsynced ``.tmp`` renamed over it), so a reader sees the old content or the new, never a mix.
"""

from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path
from typing import Any

from safecl.runfolder.errors import CorruptFileError, RunBusyError, RunFolderError

CONFIG_NAME = "config.json"
"""The run's config document (:mod:`safecl.runfolder.documents`)."""
STATUS_NAME = "status.json"
"""How far the run got, and on which machines (:func:`~safecl.runfolder.write_status`)."""
PROGRESS_NAME = "progress.csv"
"""The run's log, one row per epoch (:mod:`safecl.runfolder.progress`)."""
CHECKPOINT_DIR = "checkpoints"
"""The run's checkpoints: :data:`LAST_CHECKPOINT_NAME`, and kept ones
(:func:`~safecl.runfolder.kept_checkpoint_path`)."""
LAST_CHECKPOINT_NAME = "last.pt"
"""The checkpoint a resume starts from, in :data:`CHECKPOINT_DIR`."""
STAGED_CHECKPOINT_NAME = "last.pt.next"
"""A checkpoint of a batch of runs written and not yet committed (:mod:`safecl.runfolder.staging`)."""
POLICY_DIR = "policies"
"""The run's small policy snapshots, one per task visit and the last (what a trained run is
used from)."""
TENSORBOARD_DIR = "tensorboard"
"""The run's TensorBoard events, where its config asks for them."""
LOCK_NAME = ".lock"
"""The run folder's writer lock (:class:`FolderLock`)."""
GRID_LOCK_NAME = ".grid.lock"
"""A results folder's grid-driver lock."""


class FolderLock:
    """An exclusive, non-blocking ``flock`` on ``folder/name``, held until :meth:`release`.

    The lock belongs to the open file, so it disappears with the process: nothing to clean up
    after a crash, and a stale lock file is harmless (the next writer simply locks it). The file
    holds the holder's pid, for the error message of the next one.
    """

    def __init__(self, folder: str | Path, name: str = LOCK_NAME, what: str = "run folder") -> None:
        self.folder = Path(folder)
        self.path = self.folder / name
        self.what = what
        self._fd: int | None = None

    def acquire(self) -> "FolderLock":
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise RunBusyError(
                f"{self.folder} is in use by another process (pid {holder}): a {self.what} has one "
                "writer at a time; wait for it to finish or stop it, then try again") from None
        except BaseException:
            os.close(fd)
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> "FolderLock":
        return self.acquire() if self._fd is None else self

    def __exit__(self, *exc: Any) -> None:
        self.release()


def lock_run_folder(out: str | Path) -> FolderLock:
    """Create ``out`` if needed and take its writer lock (:class:`RunBusyError` if held)."""
    out = check_out_path(out)
    out.mkdir(parents=True, exist_ok=True)
    return FolderLock(out).acquire()


def check_out_path(out: str | Path) -> Path:
    """The run folder path, refusing an empty one and one that is a file."""
    if str(out).strip() == "":
        raise RunFolderError("the run folder path is empty; give --out a folder name")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"{out} is a file, not a run folder; choose another --out")
    return out


def name_the_file(exc: OSError, path: Path) -> OSError:
    """``exc`` with ``path`` as its file when it names none: a write to an open file that fails
    (``No space left on device``) does not say which file it was."""
    if exc.filename is None:
        exc.filename = str(path)
    return exc


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``path`` via a fsynced ``.tmp`` and a rename; the tmp file goes if anything fails."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise name_the_file(exc, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def read_json_object(path: Path) -> dict:
    """A JSON object from ``path``; :class:`CorruptFileError` naming the file otherwise."""
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CorruptFileError(path, f"is not valid JSON ({exc.__class__.__name__})") from None
    if not isinstance(doc, dict):
        raise CorruptFileError(path, "does not hold a JSON object")
    return doc
