"""Optional TensorBoard logging of a run: the scalars of ``progress.csv``, step = env steps.

Enabled with the config field ``tensorboard`` (``safecl train ... --set tensorboard=true``);
needs the ``tensorboard`` package (the ``tensorboard`` extra). Events go to the run folder's
``tensorboard/``; view them with ``tensorboard --logdir runs/``.

Every numeric column of a ``progress.csv`` row becomes a scalar of the same name (``Metrics/EpRet``,
``Eval/back/EpCost``, ...) at step ``Train/TotalSteps``; NaN cells (evaluation columns between
evaluations, window means before the first finished episode) are left out.

``progress.csv`` is the record, the events are derived from it: when a run starts or resumes,
:class:`TensorBoardLog` deletes the event files and writes the rows the log holds (after a crash
the trainer has already cut the rows past the last checkpoint) before appending new ones. A
resumed run therefore continues its curves with every step exactly once, even when events past
the checkpoint had been written before the crash.
"""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path
from typing import Any, Mapping

from safecl.columns import TOTAL_STEPS
from safecl.runfolder.files import TENSORBOARD_DIR as TB_DIR
STEP_COLUMN = TOTAL_STEPS


def _scalar(value: Any) -> float | None:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


class TensorBoardLog:
    """Writes progress rows as TensorBoard scalars; rebuilt from ``progress.csv`` on open."""

    def __init__(self, run_dir: str | Path, progress_csv: str | Path | None = None) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError as exc:  # torch raises ImportError when tensorboard is missing
            raise ValueError("config field 'tensorboard': the tensorboard package is not "
                             "installed (pip install tensorboard, or safecl[tensorboard])") from exc
        self.log_dir = Path(run_dir) / TB_DIR
        if self.log_dir.exists():
            shutil.rmtree(self.log_dir)
        self.writer = SummaryWriter(log_dir=str(self.log_dir))
        if progress_csv is not None and Path(progress_csv).exists():
            with open(progress_csv, newline="") as fh:
                for row in csv.DictReader(fh):
                    self.append(row, flush=False)
        self.writer.flush()

    def append(self, row: Mapping[str, Any], flush: bool = True) -> None:
        """Add one progress row (its numeric, finite cells) at its ``Train/TotalSteps``."""
        step = _scalar(row.get(STEP_COLUMN))
        if step is None:
            raise ValueError(f"progress row without a {STEP_COLUMN} value")
        for key, value in row.items():
            if key == STEP_COLUMN:
                continue
            x = _scalar(value)
            if x is not None:
                self.writer.add_scalar(key, x, global_step=int(step))
        if flush:
            self.writer.flush()

    def close(self) -> None:
        self.writer.close()
