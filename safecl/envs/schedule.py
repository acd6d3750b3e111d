"""The task schedule: which task is active at every environment step of a run.

The paper's sequence (spec §1, Fig. 1) is nominal, back, nominal, front, back, nominal, front,
nominal, 1,000,000 steps each: 8,000,000 steps, nominal visited 4 times, back and front twice.
One :class:`TaskSchedule`, owned by the trainer, decides every switch, so all parallel
environments change task at the same step (the authors' per-process counters did not).

Steps are counted from 0; entry ``i`` of the sequence covers steps ``[start_i, end_i)`` where
``end_i`` is ``boundaries[i]``.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from safecl.study import PAPER_SEQUENCE, PAPER_STEPS_PER_TASK


@dataclass(frozen=True)
class TaskSchedule:
    """An ordered sequence of task visits, each with its number of environment steps.

    Attributes:
        sequence: task names in visiting order (a name may repeat: a revisit).
        steps: steps of each visit; an int in the constructor means the same for every visit.
    """

    sequence: tuple[str, ...]
    steps: tuple[int, ...]

    def __init__(self, sequence: Sequence[str], steps: int | Sequence[int]) -> None:
        if isinstance(sequence, str):
            raise ValueError(
                "TaskSchedule: sequence must be a list of task names; "
                "use TaskSchedule.parse('nominal,back') for a comma-separated string"
            )
        seq = tuple(sequence)
        if not seq:
            raise ValueError("TaskSchedule: the task sequence is empty; give at least one task")
        for i, name in enumerate(seq):
            if not isinstance(name, str) or not name.strip() or name != name.strip() or "," in name:
                raise ValueError(
                    f"TaskSchedule: sequence entry {i} is {name!r}; each entry must be a "
                    "non-empty task name without spaces around it or commas"
                )
        if isinstance(steps, (int,)) and not isinstance(steps, bool):
            per_visit = (steps,) * len(seq)
        else:
            if isinstance(steps, (str, bytes, bool)) or not isinstance(steps, Iterable):
                raise ValueError(
                    f"TaskSchedule: steps must be an int or one int per visit, got {steps!r}"
                )
            per_visit = tuple(steps)
            if len(per_visit) != len(seq):
                raise ValueError(
                    f"TaskSchedule: steps has {len(per_visit)} entries for {len(seq)} visits; "
                    "give one step count per visit or a single int"
                )
        for i, n in enumerate(per_visit):
            if isinstance(n, bool) or not isinstance(n, int) or n <= 0:
                raise ValueError(
                    f"TaskSchedule: steps[{i}] = {n!r}; steps per task must be positive integers"
                )
        object.__setattr__(self, "sequence", seq)
        object.__setattr__(self, "steps", tuple(int(n) for n in per_visit))

    # --- constructors -----------------------------------------------------------------------

    @classmethod
    def paper(cls, steps_per_task: int = PAPER_STEPS_PER_TASK) -> TaskSchedule:
        """The paper's sequence: nominal, back, nominal, front, back, nominal, front, nominal."""
        return cls(PAPER_SEQUENCE, steps_per_task)

    @classmethod
    def parse(
        cls,
        text: str,
        steps_per_task: int | Sequence[int],
        valid_tasks: Iterable[str] | None = None,
    ) -> TaskSchedule:
        """A schedule from a comma-separated list such as ``"nominal,back,nominal"``.

        Blanks around names are ignored; an empty entry (``"nominal,,back"``) is an error.
        With ``valid_tasks``, unknown names are rejected too (:meth:`validate`).
        """
        if not isinstance(text, str):
            raise ValueError(f"TaskSchedule.parse: expected a comma-separated string, got {text!r}")
        names = [part.strip() for part in text.split(",")]
        if not text.strip():
            raise ValueError("TaskSchedule.parse: the task sequence is empty; e.g. 'nominal,back'")
        for i, name in enumerate(names):
            if not name:
                raise ValueError(
                    f"TaskSchedule.parse: entry {i} of {text!r} is empty; "
                    "write task names separated by single commas, e.g. 'nominal,back,nominal'"
                )
        schedule = cls(names, steps_per_task)
        if valid_tasks is not None:
            schedule.validate(valid_tasks)
        return schedule

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TaskSchedule:
        """The schedule :meth:`to_dict` wrote."""
        try:
            return cls(list(data["sequence"]), list(data["steps"]))
        except (KeyError, TypeError):
            raise ValueError(
                "TaskSchedule.from_dict: expected a mapping with 'sequence' and 'steps' lists"
            ) from None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: ``{"sequence": [...], "steps": [...]}``."""
        return {"sequence": list(self.sequence), "steps": list(self.steps)}

    def validate(self, valid_tasks: Iterable[str]) -> TaskSchedule:
        """Self if every task is in ``valid_tasks``; else ValueError naming the valid choices."""
        valid = tuple(valid_tasks)
        unknown = [t for t in self.tasks if t not in valid]
        if unknown:
            raise ValueError(
                f"TaskSchedule: unknown task(s) {', '.join(map(repr, unknown))}; "
                f"valid tasks: {', '.join(valid)}"
            )
        return self

    # --- queries ------------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.sequence)

    @property
    def total_steps(self) -> int:
        """Steps of the whole run."""
        return sum(self.steps)

    @property
    def boundaries(self) -> tuple[int, ...]:
        """Cumulative end step of each visit (exclusive); the last is ``total_steps``."""
        ends, total = [], 0
        for n in self.steps:
            total += n
            ends.append(total)
        return tuple(ends)

    @property
    def starts(self) -> tuple[int, ...]:
        """First step of each visit."""
        return (0, *self.boundaries[:-1])

    @property
    def tasks(self) -> tuple[str, ...]:
        """The distinct task names, in order of first appearance."""
        return tuple(dict.fromkeys(self.sequence))

    def index_at(self, step: int) -> int:
        """Position in the sequence of the visit that contains ``step``."""
        if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step < self.total_steps:
            raise ValueError(f"step must be an int in [0, {self.total_steps}), got {step!r}")
        return bisect.bisect_right(self.boundaries, step)

    def task_at(self, step: int) -> str:
        """The task active at ``step``."""
        return self.sequence[self.index_at(step)]

    def visit_at(self, step: int) -> tuple[str, int]:
        """``(task, visit)`` at ``step``; visit counts the task's earlier visits (0-based)."""
        i = self.index_at(step)
        task = self.sequence[i]
        return task, self.sequence[:i].count(task)

    def segments(self) -> list[tuple[int, int, str, int]]:
        """``(start, end, task, visit)`` of every visit, in order; ``end`` is exclusive."""
        out, seen = [], {}
        for start, end, task in zip(self.starts, self.boundaries, self.sequence):
            out.append((start, end, task, seen.get(task, 0)))
            seen[task] = seen.get(task, 0) + 1
        return out

    def visits(self, task: str) -> list[tuple[int, int]]:
        """``(start, end)`` of each visit of ``task`` (empty if the schedule never visits it)."""
        return [(start, end) for start, end, name, _ in self.segments() if name == task]
