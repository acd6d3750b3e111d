"""What a run folder may hold, and deleting a run (``--overwrite``) without deleting anything else.

A run folder holds :data:`RUN_ENTRIES` and nothing else; its subfolders hold only the file
endings :data:`RUN_SUBFOLDERS` names. ``--overwrite`` (:func:`clear_run_folder`) deletes a
folder only when everything in it is a run's, so a mistyped ``--out`` pointing at a home folder
or a project is refused, never emptied. A *skeleton* (:func:`is_run_skeleton`) is what a run
killed in its first moments leaves: it is cleared and the run started afresh.
"""

from __future__ import annotations

from pathlib import Path

from safecl.runfolder.documents import is_run_document
from safecl.runfolder.errors import RunFolderError
from safecl.runfolder.files import (
    CHECKPOINT_DIR,
    CONFIG_NAME,
    LAST_CHECKPOINT_NAME,
    LOCK_NAME,
    POLICY_DIR,
    PROGRESS_NAME,
    STATUS_NAME,
    TENSORBOARD_DIR,
)

RUN_SUBFOLDERS: dict[str, tuple[str, ...] | None] = {
    CHECKPOINT_DIR: (".pt", ".tmp"), POLICY_DIR: (".pt", ".tmp"), TENSORBOARD_DIR: None}
"""A run's subfolders and the file endings they may hold (None: anything, e.g. event files)."""
RUN_ENTRIES = frozenset({CONFIG_NAME, PROGRESS_NAME, STATUS_NAME, LOCK_NAME, *RUN_SUBFOLDERS})
"""What a run folder holds; ``--overwrite`` deletes these (and ``*.tmp`` files) and refuses a
folder holding anything else. A new kind of file a run writes must be added here."""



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
        if entry.name == CHECKPOINT_DIR and entry.is_dir() and all(
                e.name == f"{LAST_CHECKPOINT_NAME}.tmp" for e in entry.iterdir()):
            continue
        return False
    return True


_TMP_NAMES = frozenset(f"{name}.tmp" for name in (CONFIG_NAME, STATUS_NAME, PROGRESS_NAME))
"""The half-written files :func:`atomic_write_bytes` can leave in a run folder."""


def _remove(entry: Path) -> None:
    if entry.is_dir() and not entry.is_symlink():
        for child in entry.iterdir():
            _remove(child)
        entry.rmdir()
    else:
        entry.unlink()


def clear_run_skeleton(out: Path) -> bool:
    """Delete what the first moments of a run left in ``out`` (see :func:`is_run_skeleton`).

    Returns whether there was such a skeleton; a folder holding anything more is left alone."""
    entries = [e for e in out.iterdir() if e.name != LOCK_NAME]
    if not entries or not _is_skeleton(out, entries):
        return False
    for entry in entries:
        _remove(entry)
    return True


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
    config = out / CONFIG_NAME
    # a run: its config.json is safecl's, or (config.json damaged) it holds a run's checkpoint
    if not (is_run_document(config) or (
            not foreign and config.exists() and (out / CHECKPOINT_DIR / LAST_CHECKPOINT_NAME).exists())):
        raise RunFolderError(f"{out} is not a run folder (no config.json written by safecl); "
                             "refusing to delete it")
    if foreign:
        raise RunFolderError(f"{out} holds files that are not part of a run ({', '.join(foreign)}); "
                             "move them away before --overwrite")
    for entry in entries:
        _remove(entry)
