"""The task layout of a log: which rows belong to which visit of which task.

Every metric is read at visit boundaries (the end of a visit, the start of a revisit), so the
split of a log into visits is done once, here, and checked against the log's own ``Task/Name``
when it has one: a schedule that disagrees with what was trained is an error, not a silent
shift of every number.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Iterable, Sequence

import pandas as pd

from safecl.columns import EVAL_PREFIX, TASK_INDEX, TASK_NAME
from safecl.metrics.runs import index_groups, sequence_from_log
from safecl.study import PAPER_EPOCHS_PER_TASK, PAPER_SEQUENCE, TASKS

_EVAL_RE = re.compile(rf"^{re.escape(EVAL_PREFIX)}(?P<task>[^/]+)/(?P<what>EpRet|EpCost)$")


def known_tasks(progress: pd.DataFrame) -> tuple[str, ...]:
    """Tasks a sequence may name: nominal, back, front, and any task the log itself names."""
    names = list(TASKS)
    if TASK_NAME in progress.columns:
        names += [str(t) for t in pd.unique(progress[TASK_NAME])]
    for col in progress.columns:
        m = _EVAL_RE.match(str(col))
        if m:
            names.append(m.group("task"))
    return tuple(dict.fromkeys(names))


@dataclass(frozen=True)
class Visit:
    """One stretch of the sequence: ``task`` trained on rows ``start:stop`` of the log."""

    task: str
    start: int
    stop: int
    position: int  # index in the sequence
    number: int  # 0-based visit count of this task

    @property
    def last(self) -> int:
        return self.stop - 1


def parse_sequence(sequence: str | Sequence[str]) -> tuple[str, ...]:
    """``"nominal,back"`` or ``["nominal", "back"]`` -> ``("nominal", "back")``."""
    if isinstance(sequence, str):
        items = [s.strip() for s in sequence.split(",")]
    else:
        items = [str(s).strip() for s in sequence]
    items = [s for s in items if s]
    if not items:
        raise ValueError("the task sequence is empty")
    return tuple(items)


def task_layout(
    progress: pd.DataFrame,
    sequence: str | Sequence[str] | None = None,
    epochs_per_task: int | None = None,
) -> list[Visit]:
    """Split a log into task visits.

    ``sequence`` defaults to the log's own ``Task/Name`` / ``Task/Index`` columns, else the
    paper's sequence; ``epochs_per_task`` defaults to the visit lengths of the log's
    ``Task/Index`` column, else 50. Each entry of the sequence is one visit of ``E`` epochs; rows
    after the last visit are ignored. Raises ValueError for an unknown task, a non-positive
    ``epochs_per_task``, too few epochs, or a log whose ``Task/Name`` disagrees with the sequence.
    """
    has_index = TASK_INDEX in progress.columns and progress[TASK_INDEX].notna().all()
    seq = parse_sequence(sequence) if sequence is not None else (
        sequence_from_log(progress) if has_index and TASK_NAME in progress.columns else PAPER_SEQUENCE
    )
    valid = known_tasks(progress)
    for t in seq:
        if t not in valid:
            raise ValueError(f"unknown task {t!r} in the sequence; valid tasks: {', '.join(valid)}")
    if epochs_per_task is None and has_index:
        bounds = index_groups(progress)
        if len(bounds) < len(seq):
            raise ValueError(
                f"too few epochs: the log covers {len(bounds)} task visits but the sequence has "
                f"{len(seq)} ({', '.join(seq)})"
            )
        bounds = bounds[: len(seq)]
    else:
        E = PAPER_EPOCHS_PER_TASK if epochs_per_task is None else epochs_per_task
        if isinstance(E, bool) or int(E) != E or E < 1:
            raise ValueError(f"epochs_per_task must be a positive integer, got {epochs_per_task!r}")
        E = int(E)
        need = E * len(seq)
        if len(progress) < need:
            raise ValueError(
                f"too few epochs: the log has {len(progress)} but a sequence of {len(seq)} tasks "
                f"x {E} epochs per task needs {need}"
            )
        bounds = [(k * E, (k + 1) * E) for k in range(len(seq))]
    counts: dict[str, int] = {}
    visits = []
    for pos, (task, (start, stop)) in enumerate(zip(seq, bounds)):
        visits.append(Visit(task, start, stop, pos, counts.get(task, 0)))
        counts[task] = counts.get(task, 0) + 1
    if TASK_NAME in progress.columns:
        names = progress[TASK_NAME].to_numpy()
        for v in visits:
            bad = [i for i in range(v.start, v.stop) if names[i] != v.task]
            if bad:
                raise ValueError(
                    f"the log's {TASK_NAME} is {names[bad[0]]!r} at epoch row {bad[0]}, but the "
                    f"sequence puts {v.task!r} there (visit {v.position})"
                )
    return visits


def ordered_tasks(visits: Iterable[Visit]) -> list[str]:
    """The tasks of ``visits``, nominal, back, front first, then others in order of appearance."""
    seen = list(dict.fromkeys(v.task for v in visits))
    return [t for t in TASKS if t in seen] + [t for t in seen if t not in TASKS]
