"""A study's choice, written into its results folder: ``<results>/choices/<study>.json``.

Some studies end in a choice that later runs or chapters depend on: the working-EWC study's
lambda* picks the EWC strength its agents train at; the EWC frontier's rule picks one point of
its trade-off. A choice is a research result, so it lives beside the runs it was made from, not
in the code: the study computes it by its rule from its finished runs (:meth:`Study.derive
<safecl.studies.base.Study.derive>`) and writes it here with the rule's inputs, and every reader
(the grid, the book, the chapters) reads it back. A choice whose runs are not all finished is not
written; a chapter may still show the rule applied to what is there, marked provisional.

The file holds ``study``, ``value`` (the choice itself, JSON), ``rule`` (the function that made it),
``runs`` (the config hashes of the runs it read) and ``details`` (whatever else the rule returns,
its tables as lists of records).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import pandas as pd

from safecl.runfolder import atomic_write_text

CHOICES_DIR = "choices"
"""The folder of a results tree that holds its studies' choices."""


def choice_path(results: str | Path, study: str) -> Path:
    """Where ``study``'s choice lives in ``results``."""
    return Path(results) / CHOICES_DIR / f"{study}.json"


@dataclass(frozen=True)
class Choice:
    """A study's choice: its value, the rule, the runs it was made from, and the rule's details.

    ``recorded`` is True for a choice read from (or written to) its file: every run it needs was
    finished; False for the rule applied to an unfinished study (provisional).
    """

    study: str
    value: Any
    rule: str
    runs: tuple[str, ...]
    details: Mapping[str, Any] = field(default_factory=dict)
    recorded: bool = True

    def table(self, key: str) -> pd.DataFrame:
        """A table of the details (stored as records) as a frame."""
        return pd.DataFrame.from_records(self.details[key])

    def to_document(self) -> dict:
        return {"study": self.study, "value": self.value, "rule": self.rule,
                "runs": list(self.runs), "details": dict(self.details)}


def _plain(value: Any) -> Any:
    """``value`` as JSON holds it: tuples as lists, frames as records (NaN stays NaN, which
    Python's JSON reads back)."""
    if isinstance(value, pd.DataFrame):
        named = value if isinstance(value.index, pd.RangeIndex) else value.reset_index()
        return [_plain(r) for r in named.to_dict("records")]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):  # numpy scalars
        value = value.item()
    return value


def make_choice(study: str, value: Any, rule: str, runs: tuple[str, ...],
                details: Mapping[str, Any], recorded: bool = True) -> Choice:
    """A :class:`Choice` whose value and details are plain JSON (as its file holds them), so a
    choice just made and one read back compare equal."""
    return Choice(study, _plain(value), rule, tuple(runs), _plain(details), recorded)


def write_choice(results: str | Path, choice: Choice) -> Path:
    """Write ``choice`` to its file (atomically), unless the file already holds it; its path."""
    path = choice_path(results, choice.study)
    text = json.dumps(choice.to_document(), indent=1, sort_keys=True) + "\n"
    if not path.exists() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text)
    return path


def read_choice(results: str | Path, study: str) -> Choice | None:
    """``study``'s recorded choice in ``results``, or None when it has none."""
    path = choice_path(results, study)
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text())
        return Choice(doc["study"], doc["value"], doc["rule"], tuple(doc["runs"]), doc["details"])
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"{path} is not a study's choice ({exc}); delete it and the study "
                         "writes it again from its runs") from None
