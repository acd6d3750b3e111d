"""``progress.csv``: the run's log, one row per epoch, and how much of a log can be trusted.

Two ways to read one, both here: :func:`read_log` (its lines, and how many rows are complete
and in order: what a resume, a fork and the grid's cache check need) and
:func:`read_progress_frame` (a DataFrame: what the metrics, the grid's status and the reports
read). A file that cannot be read fails with one :class:`CorruptFileError` naming it.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from safecl.columns import EPOCH
from safecl.runfolder.errors import CorruptFileError
from safecl.runfolder.files import atomic_write_text, name_the_file

if TYPE_CHECKING:
    import pandas as pd

EPOCH_COLUMN = EPOCH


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


def read_progress_frame(path: str | Path, columns: Sequence[str] | None = None) -> "pd.DataFrame":
    """A progress log as a DataFrame, one row per line of the file (``columns``: only those).

    The one parser of ``progress.csv`` files into frames. A missing file raises
    :class:`FileNotFoundError`; one that is empty, not text or not CSV, or lacks one of
    ``columns``, raises :class:`CorruptFileError` naming it. The values are as pandas reads them;
    what a log must hold to be measured is :func:`safecl.metrics.check_progress`'s business.
    """
    import pandas as pd  # here, not at the top: training never reads a log as a frame

    path = Path(path)
    wanted = None if columns is None else set(columns)
    try:
        frame = pd.read_csv(path, usecols=None if wanted is None else (lambda name: name in wanted))
    except pd.errors.EmptyDataError:
        raise CorruptFileError(path, "is empty: not a progress log") from None
    except UnicodeDecodeError:
        raise CorruptFileError(path, "is not a text progress log") from None
    except pd.errors.ParserError as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise CorruptFileError(path, f"is not a CSV progress log ({first})") from None
    if columns is not None:
        missing = [c for c in columns if c not in frame.columns]
        if missing:
            raise CorruptFileError(path, f"has no column {missing[0]!r}")
        frame = frame[list(columns)]
    return frame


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
        try:
            with open(self.path, "w" if new_file else "a", newline="") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            raise name_the_file(exc, self.path)
        self.lines.extend(text.splitlines(keepends=True))
