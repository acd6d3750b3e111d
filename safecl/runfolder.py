"""Run folders that cannot be corrupted: one writer, verified checkpoints, self-repairing states.

A run folder (see :mod:`safecl.train`) is written by exactly one process at a time. The writer
holds an exclusive ``fcntl.flock`` on ``<run>/.lock`` for as long as it trains; the OS drops the
lock when the process dies, however it dies, so a crash never leaves a stale lock behind. A second
writer (another ``safecl train``, ``--resume``, ``--overwrite`` or a grid worker) fails at once
with :class:`RunBusyError` naming the holder's pid. A grid driver likewise locks its results
folder (``<results>/.grid.lock``).

Checkpoints are written in format 2: the pickled training state (``torch.save``, loaded back with
``weights_only=True``) wrapped together with its SHA-256, so damaged bytes are detected instead of
resumed from. The state carries the run's config hash and a copy of ``progress.csv`` up to the
checkpoint's epoch. Before a resume, :func:`open_run` checks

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

The module also holds the folder's files as the loop writes them: ``config.json``
(:func:`run_config_document`), ``status.json`` (:func:`write_status`, :func:`run_status`),
``progress.csv`` (:class:`ProgressLog`) and the checkpoint codec (:func:`encode_checkpoint`,
:func:`read_checkpoint`, and :func:`arrays_to_tensors` / :func:`tensors_to_arrays` for the numpy
parts of a state).

Format 1 (folders written before this module: a bare state dict, no checksum, no copy of the log)
still resumes and still counts as cached; the first resume verifies it against the log and
rewrites the checkpoint in format 2 (:func:`upgrade_legacy_checkpoint`). Finished folders are only
read, never rewritten.
"""

from __future__ import annotations

import csv
import errno
import fcntl
import hashlib
import io
import json
import os
import platform
import subprocess
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from safecl.columns import EPOCH
from safecl.config import SPEED_FIELDS, TrainConfig, config_hash

CHECKPOINT_FORMAT = 2
LOCK_NAME = ".lock"
GRID_LOCK_NAME = ".grid.lock"
RUN_SUBFOLDERS: dict[str, tuple[str, ...] | None] = {
    "checkpoints": (".pt", ".tmp"), "policies": (".pt", ".tmp"), "tensorboard": None}
"""A run's subfolders and the file endings they may hold (None: anything, e.g. event files)."""
RUN_ENTRIES = frozenset({"config.json", "progress.csv", "status.json", LOCK_NAME, *RUN_SUBFOLDERS})
"""What a run folder holds; ``--overwrite`` deletes these (and ``*.tmp`` files) and refuses a
folder holding anything else. A new kind of file a run writes must be added here."""
EPOCH_COLUMN = EPOCH


# --- errors -------------------------------------------------------------------------------------


class SafeclError(Exception):
    """An expected failure: the command line prints its message as one line, exit status 2."""


class RunFolderError(SafeclError, FileExistsError):
    """The output folder holds something this run must not touch, or cannot continue from."""

    def __str__(self) -> str:  # FileExistsError would print "[Errno None] ..." for some args
        return str(self.args[0]) if self.args else ""


class RunBusyError(RunFolderError):
    """Another live process holds the folder's lock."""


class CorruptFileError(SafeclError, ValueError):
    """A file of a run folder cannot be read as what it should be; the message names the file."""

    def __init__(self, path: str | Path, problem: str, fix: str = "") -> None:
        self.path = Path(path)
        super().__init__(f"{self.path}: {problem}" + (f"; {fix}" if fix else ""))


def describe_os_error(exc: OSError) -> str:
    """One line for an OS error: what went wrong and on which file (``No space left ...: path``)."""
    what = exc.strerror or (errno.errorcode.get(exc.errno, "") if exc.errno else "") or str(exc)
    if exc.filename is not None:
        where = str(exc.filename)
        if exc.filename2 is not None:
            where += f" -> {exc.filename2}"
        return f"{what}: {where}"
    return what


def _note(message: str) -> None:
    """Tell the user what was repaired; one line on stderr."""
    print(f"safecl: note: {message}", file=sys.stderr, flush=True)


# --- the lock -----------------------------------------------------------------------------------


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


# --- small file helpers -------------------------------------------------------------------------


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``path`` via a fsynced ``.tmp`` and a rename; the tmp file goes if anything fails."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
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


def read_status(run_dir: str | Path) -> dict[str, Any]:
    """``status.json`` of a run folder, ``{"state": "missing", "epoch": 0}`` when absent."""
    path = Path(run_dir) / "status.json"
    if not path.exists():
        return {"state": "missing", "epoch": 0}
    doc = read_json_object(path)
    if doc.get("state") not in ("running", "finished", "failed") or not isinstance(doc.get("epoch"), int):
        raise CorruptFileError(path, "is not a run status (needs a state and an integer epoch)")
    return doc


def run_status(run_dir: str | Path) -> dict[str, Any]:
    """``{"state": "finished"|"running"|"failed"|"missing", "epoch": k, ...}`` of a run folder.

    A ``status.json`` that cannot be read raises :class:`~safecl.runfolder.CorruptFileError`.
    """
    return read_status(run_dir)


def config_from_document(doc: dict, path: Path) -> TrainConfig:
    """The :class:`TrainConfig` of a ``config.json`` document (extra keys are its annotations)."""
    names = {f.name for f in fields(TrainConfig)}
    try:
        return TrainConfig.from_dict({k: v for k, v in doc.items() if k in names})
    except (TypeError, ValueError) as exc:
        raise CorruptFileError(path, f"does not hold a valid run config ({exc})") from None


def read_run_config(run_dir: str | Path) -> TrainConfig:
    """The config in ``config.json``, after checking that the file was not edited by hand."""
    path = Path(run_dir) / "config.json"
    doc = read_json_object(path)
    cfg = config_from_document(doc, path)
    stored = doc.get("config_hash")
    if stored is not None and stored != config_hash(cfg):
        raise CorruptFileError(
            path, f"was edited after the run started (its fields hash to {config_hash(cfg)}, it "
            f"records {stored})", "restore the original or start again with --overwrite")
    return cfg


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _versions() -> dict[str, str]:
    import gymnasium
    import mujoco

    import safecl

    return {"python": platform.python_version(), "torch": torch.__version__,
            "numpy": np.__version__, "gymnasium": gymnasium.__version__,
            "mujoco": mujoco.__version__, "safecl": safecl.__version__}


def run_config_document(cfg: TrainConfig) -> dict[str, Any]:
    """The content of ``config.json``: the config plus what it implies and where it ran."""
    return {
        **cfg.to_dict(),
        "schedule": {"tasks": list(cfg.tasks), "steps_per_task": cfg.steps_per_task},
        "epochs_per_task": cfg.epochs_per_task,
        "total_epochs": cfg.total_epochs,
        "config_hash": config_hash(cfg),
        "versions": _versions(),
        "git_commit": _git_commit(),
    }


def load_run_config(run_dir: str | Path) -> TrainConfig:
    """The :class:`TrainConfig` stored in a run folder's ``config.json``."""
    path = Path(run_dir) / "config.json"
    return config_from_document(read_json_object(path), path)


def is_run_document(path: Path) -> bool:
    """True when ``path`` is a ``config.json`` written by :func:`safecl.train.train`."""
    try:
        doc = read_json_object(path)
        config_from_document(doc, path)
    except (OSError, CorruptFileError):
        return False
    return "config_hash" in doc


# --- progress.csv -------------------------------------------------------------------------------


def split_log(text: str) -> tuple[list[str], int]:
    """Lines of a progress log (header first) and how many rows are complete and in order.

    A row is complete when it ends with a newline, has the header's number of fields and its
    ``Train/Epoch`` is its position (1, 2, ...); counting stops at the first row that is not.
    """
    lines = text.splitlines(keepends=True)
    if not lines or not lines[0].endswith("\n"):
        return lines, 0
    header = next(csv.reader([lines[0]]))
    epoch_at = header.index(EPOCH_COLUMN) if EPOCH_COLUMN in header else None
    good = 0
    for i, line in enumerate(lines[1:]):
        if not line.endswith("\n"):
            break
        values = next(csv.reader([line]), [])
        if len(values) != len(header):
            break
        if epoch_at is not None and values[epoch_at] != str(i + 1):
            break
        good += 1
    return lines, good


def read_log(path: Path) -> tuple[list[str], int]:
    """:func:`split_log` of the file (no lines when it is missing)."""
    if not path.exists():
        return [], 0
    try:
        with open(path, newline="") as fh:  # keep the csv module's \r\n line ends as written
            return split_log(fh.read())
    except UnicodeDecodeError:
        raise CorruptFileError(path, "is not a text progress log") from None


class ProgressLog:
    """``progress.csv``: one row per epoch, fixed columns, each row fsynced as it is written.

    The log keeps its own text (header and rows, as written) so that every checkpoint can carry a
    copy of it: a resume restores rows the file lost (:func:`open_run`).
    """

    def __init__(self, path: Path, lines: list[str] | None = None) -> None:
        self.path = path
        self.lines: list[str] = list(lines or [])
        self.columns: list[str] | None = next(csv.reader([self.lines[0]])) if self.lines else None

    def rewrite(self) -> None:
        """Make the file hold exactly the kept lines (the rows up to the resumed checkpoint)."""
        atomic_write_text(self.path, "".join(self.lines))

    def text(self) -> str:
        return "".join(self.lines)

    def append(self, row: dict[str, Any]) -> None:
        new_file = self.columns is None
        if new_file:
            self.columns = list(row)
        missing = set(row) ^ set(self.columns)
        if missing:
            raise RuntimeError(f"progress row columns changed: {sorted(missing)}")
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.columns)
        if new_file:
            writer.writeheader()
        writer.writerow({k: repr(float(v)) if isinstance(v, (float, np.floating)) else v
                         for k, v in row.items()})
        text = buf.getvalue()
        with open(self.path, "w" if new_file else "a", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        self.lines.extend(text.splitlines(keepends=True))


# --- checkpoints --------------------------------------------------------------------------------


def arrays_to_tensors(obj: Any) -> Any:
    """numpy arrays and scalars -> tensors and Python numbers, so ``weights_only`` loads it.

    An array becomes ``{"__ndarray__": tensor}`` (a copy, contiguous), so that
    :func:`tensors_to_arrays` gives back numpy arrays of the same dtype and values; dicts, lists
    and tuples are converted throughout (tuples become lists).
    """
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(obj).copy())}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: arrays_to_tensors(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [arrays_to_tensors(v) for v in obj]
    return obj


def tensors_to_arrays(obj: Any) -> Any:
    """The inverse of :func:`arrays_to_tensors`: wrapped tensors back to numpy arrays."""
    if isinstance(obj, dict):
        if set(obj) == {"__ndarray__"}:
            return obj["__ndarray__"].numpy()
        return {k: tensors_to_arrays(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [tensors_to_arrays(v) for v in obj]
    return obj


def encode_checkpoint(state: dict) -> bytes:
    """Format 2: ``{"format", "sha256", "epoch", "config_hash", "payload"}``, payload the state."""
    inner = io.BytesIO()
    torch.save(state, inner)
    payload = inner.getvalue()
    outer = {"format": CHECKPOINT_FORMAT, "sha256": hashlib.sha256(payload).hexdigest(),
             "epoch": int(state["epoch"]), "config_hash": state["config_hash"],
             "payload": torch.frombuffer(bytearray(payload), dtype=torch.uint8)}
    buf = io.BytesIO()
    torch.save(outer, buf)
    return buf.getvalue()


@dataclass
class Checkpoint:
    state: dict
    format: int
    path: Path

    @property
    def epoch(self) -> int:
        return int(self.state["epoch"])

    @property
    def log_text(self) -> str | None:
        return self.state.get("progress_csv")


def read_checkpoint(path: Path) -> Checkpoint:
    """Load and verify a checkpoint (format 2 checksum; format 1 as it is); never runs code."""
    damaged = "restore it from a backup or start again with --overwrite"
    try:
        outer = torch.load(path, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds for a damaged zip/pickle
        raise CorruptFileError(path, f"cannot be read as a checkpoint ({type(exc).__name__})",
                               damaged) from None
    if not isinstance(outer, dict):
        raise CorruptFileError(path, "is not a safecl checkpoint", damaged)
    if outer.get("format") == CHECKPOINT_FORMAT:
        payload = outer["payload"].numpy().tobytes() if isinstance(outer.get("payload"), torch.Tensor) else b""
        if hashlib.sha256(payload).hexdigest() != outer.get("sha256"):
            raise CorruptFileError(path, "fails its checksum: the file was damaged", damaged)
        try:
            state = torch.load(io.BytesIO(payload), weights_only=True)
        except Exception as exc:  # noqa: BLE001
            raise CorruptFileError(path, f"holds an unreadable state ({type(exc).__name__})",
                                   damaged) from None
        fmt = CHECKPOINT_FORMAT
    else:
        state, fmt = outer, 1
    if not isinstance(state, dict) or not isinstance(state.get("epoch"), int) or "agent" not in state:
        raise CorruptFileError(path, "is not a safecl checkpoint", damaged)
    return Checkpoint(state, fmt, path)


def upgrade_legacy_checkpoint(ckpt: Checkpoint, log_lines: list[str]) -> Checkpoint:
    """Rewrite a format-1 checkpoint as format 2, with a copy of the verified log."""
    state = {**ckpt.state, "progress_csv": "".join(log_lines[: ckpt.epoch + 1])}
    atomic_write_bytes(ckpt.path, encode_checkpoint(state))
    return Checkpoint(state, CHECKPOINT_FORMAT, ckpt.path)


# --- opening a run folder -----------------------------------------------------------------------


def write_status(out: Path, state: str, epoch: int, total_epochs: int) -> None:
    atomic_write_text(out / "status.json", json.dumps(
        {"state": state, "epoch": epoch, "total_epochs": total_epochs, "format": CHECKPOINT_FORMAT}))


@dataclass
class OpenedRun:
    """What :func:`open_run` found: a finished run, or where training starts."""

    finished: bool
    start_epoch: int = 0
    state: dict | None = None
    log_lines: list[str] = field(default_factory=list)
    """``progress.csv`` as it must read before the next epoch (header and ``start_epoch`` rows)."""


def is_run_skeleton(out: str | Path) -> bool:
    """Whether ``out`` holds only the start of a run (killed before ``config.json`` was written)."""
    out = Path(out)
    entries = [e for e in out.iterdir() if e.name != LOCK_NAME] if out.is_dir() else []
    return bool(entries) and _is_skeleton(out, entries) or (out.is_dir() and not entries and
                                                            (out / LOCK_NAME).exists())


def _is_skeleton(out: Path, entries: list[Path]) -> bool:
    """Only what the first moments of a run leave: ``checkpoints/`` without a checkpoint, tmp files."""
    for entry in entries:
        if entry.name in _TMP_NAMES and entry.is_file():
            continue
        if entry.name == "checkpoints" and entry.is_dir() and all(
                e.name == "last.pt.tmp" for e in entry.iterdir()):
            continue
        return False
    return True


_TMP_NAMES = frozenset(f"{name}.tmp" for name in ("config.json", "status.json", "progress.csv"))
"""The half-written files :func:`atomic_write_bytes` can leave in a run folder."""


def _remove(entry: Path) -> None:
    if entry.is_dir() and not entry.is_symlink():
        for child in entry.iterdir():
            _remove(child)
        entry.rmdir()
    else:
        entry.unlink()


def clear_run_folder(out: Path) -> None:
    """Delete the run that ``out`` holds (``--overwrite``), refusing anything else.

    Deleted only when every entry is a run's (:data:`RUN_ENTRIES`, ``*.tmp``) and ``config.json``
    is a run document (or, damaged, sits beside a checkpoint); never the working directory or
    one of its parents.
    """
    here = Path.cwd().resolve()
    target = out.resolve()
    if target == here or target in here.parents:
        raise RunFolderError(f"{out} is the working directory or one of its parents; refusing to delete it")
    entries = [e for e in out.iterdir() if e.name != LOCK_NAME]
    if not entries or _is_skeleton(out, entries):
        for entry in entries:
            _remove(entry)
        return
    foreign = sorted(e.name for e in entries if e.name not in RUN_ENTRIES and not e.name.endswith(".tmp"))
    for sub, endings in RUN_SUBFOLDERS.items():
        if (out / sub).is_dir() and endings is not None:
            foreign += sorted(f"{sub}/{e.name}" for e in (out / sub).iterdir()
                              if not (e.is_file() and e.name.endswith(endings)))
    ckpt_dir = out / "checkpoints"
    # a run: its config.json is safecl's, or (config.json damaged) it holds a run's checkpoint
    if not (is_run_document(out / "config.json") or (
            not foreign and (out / "config.json").exists() and (ckpt_dir / "last.pt").exists())):
        raise RunFolderError(f"{out} is not a run folder (no config.json written by safecl); "
                             "refusing to delete it")
    if foreign:
        raise RunFolderError(f"{out} holds files that are not part of a run ({', '.join(foreign)}); "
                             "move them away before --overwrite")
    for entry in entries:
        _remove(entry)


def _start_new(cfg: TrainConfig, out: Path, document: Callable[[TrainConfig], dict]) -> OpenedRun:
    atomic_write_text(out / "config.json", json.dumps(document(cfg), indent=2))
    (out / "checkpoints").mkdir(exist_ok=True)
    return OpenedRun(finished=False)


def open_run(cfg: TrainConfig, out: Path, resume: bool, overwrite: bool,
             document: Callable[[TrainConfig], dict]) -> OpenedRun:
    """Check, repair and prepare the locked run folder ``out`` for ``cfg`` (see the module doc).

    Raises :class:`RunFolderError` (with the way out) when the folder must not be used, and
    :class:`CorruptFileError` naming the file that cannot be trusted.
    """
    entries = [e for e in out.iterdir() if e.name != LOCK_NAME]
    if entries and _is_skeleton(out, entries):
        for entry in entries:  # killed (or out of disk) while the folder was being created
            _remove(entry)
        entries = []
    if entries and overwrite:
        clear_run_folder(out)
        entries = []
    if not entries:
        return _start_new(cfg, out, document)
    if not (out / "config.json").exists():
        raise RunFolderError(f"{out} is not empty and holds no run (no config.json); choose another --out")
    existing = read_run_config(out)
    diff = sorted(k for k, v in cfg.to_dict().items() if existing.to_dict().get(k) != v)
    if any(k not in SPEED_FIELDS for k in diff):  # speed fields may differ (same maths)
        raise RunFolderError(
            f"{out} holds a different run (fields differ: {diff}); use --overwrite to replace it")
    total = cfg.total_epochs
    ckpt_path = out / "checkpoints" / "last.pt"
    ckpt = read_checkpoint(ckpt_path) if ckpt_path.exists() else None
    if ckpt is not None and ckpt.state.get("config_hash") != config_hash(cfg):
        raise RunFolderError(
            f"{ckpt_path} belongs to another run (config hash {ckpt.state.get('config_hash')}, this "
            f"run's is {config_hash(cfg)}); put back this run's checkpoint or start again with --overwrite")
    if ckpt is not None and not 0 < ckpt.epoch <= total:
        raise CorruptFileError(ckpt_path, f"is at epoch {ckpt.epoch}, outside 1..{total}",
                               "start again with --overwrite")
    try:
        status = read_status(out)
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

    log_path = out / "progress.csv"
    try:
        disk_lines, disk_good = read_log(log_path)
    except CorruptFileError:
        if ckpt is None or ckpt.log_text is None:
            raise
        disk_lines, disk_good = [], 0  # garbage: restored from the checkpoint's copy below
    finished = ckpt_epoch == total
    if ckpt is None and status["state"] == "finished":
        # a finished run whose checkpoint is gone (e.g. the committed results): its log is the run
        if disk_good != total:
            raise RunFolderError(
                f"{out}: status.json says finished but {log_path} has {disk_good} of {total} rows and "
                "there is no checkpoint to restore them from; start again with --overwrite")
        finished = True
    if not resume:
        if finished:
            raise RunFolderError(f"{out} holds a finished run; use --overwrite to replace it")
        raise RunFolderError(
            f"{out} holds an unfinished run of this config (epoch {ckpt_epoch}); use --resume to "
            "continue it or --overwrite to start again")

    # resume: bring the log and the status in line with the checkpoint
    if ckpt is None:
        log_lines = disk_lines if finished else []
    elif ckpt.log_text is not None:
        log_lines = ckpt.log_text.splitlines(keepends=True)
        if disk_lines[: ckpt_epoch + 1] != log_lines:
            _note(f"{log_path} did not match the checkpoint (it had {disk_good} good rows, the "
                  f"checkpoint is at epoch {ckpt_epoch}); restored its rows from the checkpoint")
    elif disk_good < ckpt_epoch:
        raise RunFolderError(
            f"{log_path} has {disk_good} complete rows but the checkpoint is at epoch {ckpt_epoch} "
            "and, written before checkpoints kept a copy of the log, cannot restore them; start "
            "again with --overwrite")
    else:
        log_lines = disk_lines[: ckpt_epoch + 1]
        ckpt = upgrade_legacy_checkpoint(ckpt, log_lines)
        _note(f"upgraded {ckpt_path} to checkpoint format {CHECKPOINT_FORMAT} "
              "(checksummed, with a copy of the log)")
    if ckpt is not None:
        want = "finished" if finished else ("failed" if status["state"] == "failed" else "running")
        if status["state"] != want or status["epoch"] != ckpt_epoch:
            # the checkpoint was written, the status after it was not (or was damaged)
            write_status(out, want, ckpt_epoch, total)
            if finished:
                _note(f"{out}: the final checkpoint was written but not the final status; "
                      "marked finished")
    if finished:
        if disk_lines != log_lines:
            atomic_write_text(log_path, "".join(log_lines))
        return OpenedRun(finished=True, start_epoch=total, log_lines=log_lines)
    (out / "checkpoints").mkdir(exist_ok=True)  # killed between config.json and this folder
    return OpenedRun(finished=False, start_epoch=ckpt_epoch,
                     state=ckpt.state if ckpt is not None else None, log_lines=log_lines)


def is_finished_run(run_dir: str | Path) -> bool:
    """Whether a run folder is a finished run the grid may reuse as cached.

    Its status says finished and its ``progress.csv`` holds every epoch, in order; anything else
    (a damaged log, an unreadable status) is not cached, so the grid resumes it and the resume
    repairs it or says what is wrong.
    """
    try:
        status = read_status(run_dir)
    except (CorruptFileError, OSError):
        return False
    if status["state"] != "finished":
        return False
    try:
        lines, good = read_log(Path(run_dir) / "progress.csv")
    except (CorruptFileError, OSError):
        return False
    total = status.get("total_epochs", status["epoch"])
    return good == total == status["epoch"] and len(lines) == total + 1
