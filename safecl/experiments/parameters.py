"""The parameters of each notebook, declared once: name, type, default and meaning.

Papermill needs each notebook's ``parameters`` cell to assign its defaults; the book
(:mod:`safecl.experiments.book`) passes what it knows (profile, results folder, ...) to the
notebooks that declare it, and each notebook checks what it received in its first cell
(:func:`check`). Those three must agree, so they all read :data:`NOTEBOOKS`, and
``tests/experiments/test_parameters.py`` holds every notebook's ``parameters`` cell to it.
A new parameter is one :class:`Parameter` added to a notebook's tuple and one line in its cell.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from safecl.config import FAULT_MODELS, PROFILES, ROBOTS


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
MAX_PARALLEL = Parameter("max_parallel", int, None, "runs trained at once (default: by cores)")
TRAIN_MISSING = Parameter("train_missing", bool, True, "train the runs that are not finished")
MEDIA_DIR = Parameter("media_dir", str, None,
                      "where the videos are written (default book/generated/media/videos, which the "
                      "build copies beside the pages)")

NOTEBOOKS: Mapping[str, tuple[Parameter, ...]] = {
    "tasks": (PROFILE,
              Parameter("fault_model", str, "paper", "which leg edits the pictures show", FAULT_MODELS),
              Parameter("rollout_steps", int, 300, "steps of the random rollouts per task"),
              Parameter("seed", int, 0, "the rollouts' seed")),
    "results": (PROFILE, ROBOT, RESULTS_DIR, REFERENCE_DIR,
                Parameter("seeds", list, None, "the seeds to show (default: the profile's)"),
                MAX_PARALLEL, TRAIN_MISSING),
    "watch": (PROFILE, RESULTS_DIR,
              Parameter("seed", int, 0, "the seed whose agents are filmed"),
              Parameter("steps", int, None, "steps per clip (default: one episode)"),
              MEDIA_DIR),
    "lambda_study": (PROFILE, RESULTS_DIR, REFERENCE_DIR, MAX_PARALLEL, TRAIN_MISSING),
    "working_ewc": (PROFILE, RESULTS_DIR, REFERENCE_DIR, MAX_PARALLEL, TRAIN_MISSING),
    "performance": (PROFILE, RESULTS_DIR,
                    Parameter("raw_steps", int, 3000, "steps of each raw environment-rate timing"),
                    TRAIN_MISSING,
                    Parameter("benchmark_file", str, None,
                              "a benchmark JSON to show (default: the newest committed)")),
    "validation": (Parameter("results_dir", str, None,
                             "the paper study's results, whatever the profile (default results/paper)"),
                   REFERENCE_DIR,
                   Parameter("ablations_dir", str, None,
                             "the ablation runs (default results/validation-ablations)"),
                   Parameter("epochs", int, 50, "epochs compared (the first task)")),
}
"""Each notebook's parameters, in the order of its ``parameters`` cell."""


def defaults(notebook: str) -> dict[str, Any]:
    """The notebook's parameters at their defaults (what its ``parameters`` cell assigns)."""
    return {p.name: p.default for p in NOTEBOOKS[notebook]}


def check(notebook: str, namespace: Mapping[str, Any]) -> None:
    """Check the notebook's parameters as they are in ``namespace`` (its ``globals()``), failing
    in its first cell with a message naming the bad one."""
    for parameter in NOTEBOOKS[notebook]:
        parameter.check(namespace[parameter.name])


def takes(notebook: str, parameter: Parameter) -> bool:
    """Whether the notebook declares ``parameter`` itself (not only one of the same name: the
    validation chapter's ``results_dir`` is always the paper study's)."""
    return any(p is parameter for p in NOTEBOOKS[notebook])
