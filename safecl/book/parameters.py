"""A notebook parameter, declared once: name, type, default and meaning; and those several
chapters share.

Papermill needs each notebook's ``parameters`` cell to assign its defaults; the book
(:mod:`safecl.book.build`) passes what it knows (profile, results folder, ...) to the
notebooks that declare it, and each notebook checks what it received in its first cell. The
chapters declare their parameters in :mod:`safecl.book.chapters`; a new parameter is one
:class:`Parameter` in a chapter's tuple there and one line in the notebook's cell.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from safecl.config import PROFILES
from safecl.study import ROBOTS


@dataclass(frozen=True)
class Parameter:
    name: str
    type: type
    default: Any
    meaning: str
    choices: tuple | None = None
    """The allowed values, when there are few."""

    def check(self, value: Any) -> None:
        """Raise naming the parameter when ``value`` is not of its type or not one of its choices."""
        if value is None and self.default is None:
            return
        if not isinstance(value, self.type) or isinstance(value, bool) and self.type is int:
            raise TypeError(f"parameter {self.name!r} must be {self.type.__name__}, "
                            f"got {type(value).__name__} {value!r}")
        if self.choices is not None and value not in self.choices:
            raise ValueError(f"parameter {self.name!r} must be one of {self.choices}, got {value!r}")


PROFILE = Parameter("profile", str, "smoke", "the config profile whose runs the chapter shows",
                    tuple(PROFILES))
ROBOT = Parameter("robot", str, "halfcheetah", "the robot of the chapter", ROBOTS)
RESULTS_DIR = Parameter("results_dir", str, None, "the results folder (default results/<profile>)")
REFERENCE_DIR = Parameter("reference_dir", str, None,
                          "the authors' published logs (default: where `safecl reference` puts them)")
FOLLOWUP_DIR = Parameter("followup_dir", str, None,
                         "the follow-up study's logs (default: where `safecl reference fetch "
                         "--followup` puts them)")
MAX_PARALLEL = Parameter("max_parallel", int, None, "runs trained at once (default: by cores)")
TRAIN_MISSING = Parameter("train_missing", bool, True, "train the runs that are not finished")
MEDIA_DIR = Parameter("media_dir", str, None,
                      "where the videos are written (the build passes book/generated/media/videos, "
                      "which it copies beside the pages; default a new temporary folder, so that a "
                      "run of the chapter on its own leaves the book's videos alone)")
