"""The run folder's errors, and the one-line forms the command line prints.

:class:`SafeclError` is every expected failure (the command line prints its message as one line,
exit status 2); the others say what is wrong with a folder or one of its files.
"""

from __future__ import annotations

import errno
import sys
from pathlib import Path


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
