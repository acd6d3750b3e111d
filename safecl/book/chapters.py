"""The book's executed chapters: one :class:`Chapter` entry per notebook.

A chapter is a notebook ``notebooks/<name>.ipynb`` and its entry in :data:`CHAPTERS`: the
parameters its first cell (tagged ``parameters``, for papermill) assigns, and the executions the
book makes of it for a profile (:class:`NotebookJob`: the page written, the parameters passed,
the runs it reads, so that it is executed again when they change). The notebook's next cell calls
:func:`check`. ``_toc.yml`` places each page in the book; ``tests/book/test_chapters.py``
holds every notebook's cell to its entry and ``_toc.yml`` to the pages the entries write. The
parameters several chapters share are in :mod:`safecl.book.parameters`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Callable, Mapping

from safecl.grid.specs import RunSpec
from safecl.book.parameters import (
    FOLLOWUP_DIR, MAX_PARALLEL, MEDIA_DIR, PROFILE, REFERENCE_DIR, RESULTS_DIR, ROBOT, TRAIN_MISSING,
    Parameter,
)
from safecl.study import FAULT_MODELS


@dataclass(frozen=True)
class NotebookJob:
    """One execution of a notebook: source name, output name, extra parameters, runs it reads.

    ``title``, when given, replaces the notebook's first heading in the executed copy (the
    results notebook runs once per robot and each page needs its own title).
    """

    source: str
    output: str
    parameters: dict = field(default_factory=dict)
    studies: tuple[str, ...] = ()
    """The studies whose runs the execution reads (:data:`safecl.studies.STUDIES`; a study's
    ``reads`` come with it), of the robot in ``parameters`` when it names one."""
    title: str | None = None
    read_globs: tuple[str, ...] = ()
    """Further input files, as globs relative to the repository root."""

    def reads(self, profile: str, results) -> tuple[RunSpec, ...]:
        """The runs it reads in ``results``: its studies' (as they stand: a stage waiting for
        a choice has none yet)."""
        from safecl.studies import get_study

        robot = self.parameters.get("robot")
        specs = [spec for name in with_reads(self.studies)
                 for spec in get_study(name).runs(profile, results)]
        return tuple(s for s in specs if robot is None or s.config.robot == robot)


@dataclass(frozen=True)
class Chapter:
    """One notebook of the book: its parameters (in the order of its ``parameters`` cell) and
    its executions for a profile (``jobs(profile)``)."""

    notebook: str
    parameters: tuple[Parameter, ...]
    jobs: Callable[[str], tuple[NotebookJob, ...]]


def with_reads(names) -> tuple[str, ...]:
    """``names`` and the studies they read (:attr:`Study.reads <safecl.studies.Study.reads>`),
    each once, in the registry's order."""
    from safecl.studies import STUDIES

    wanted, queue = set(), list(names)
    while queue:
        name = queue.pop()
        if name not in wanted:
            wanted.add(name)
            queue += STUDIES[name].reads
    return tuple(name for name in STUDIES if name in wanted)


CHAPTERS: Mapping[str, Chapter] = MappingProxyType({c.notebook: c for c in (
    Chapter("tasks", (
        PROFILE,
        Parameter("fault_model", str, "paper", "which leg edits the pictures show", FAULT_MODELS),
        Parameter("rollout_steps", int, 300, "steps of the random rollouts per task"),
        Parameter("seed", int, 0, "the rollouts' seed")),
        lambda profile: (NotebookJob("tasks", "tasks"),)),
    Chapter("results", (
        PROFILE, ROBOT, RESULTS_DIR, REFERENCE_DIR,
        Parameter("seeds", list, None, "the seeds to show (default: the profile's)"),
        MAX_PARALLEL, TRAIN_MISSING),
        lambda profile: (
            NotebookJob("results", "results_halfcheetah", {"robot": "halfcheetah"}, ("paper",),
                        title="Results: HalfCheetah"),
            NotebookJob("results", "results_ant", {"robot": "ant"}, ("paper",),
                        title="Results: Ant"))),
    Chapter("watch", (
        PROFILE, RESULTS_DIR,
        Parameter("seed", int, 0, "the seed whose agents are filmed"),
        Parameter("steps", int, None, "steps per clip (default: one episode; 30 at smoke scale)"),
        MEDIA_DIR),
        lambda profile: (NotebookJob(
            "watch", "watch", {}, ("paper", "working-ewc"),
            read_globs=(f"results/{profile}/study/*/*/seed0-*/policies/last.pt",)),)),
    Chapter("lambda_study", (PROFILE, RESULTS_DIR, REFERENCE_DIR, MAX_PARALLEL, TRAIN_MISSING),
            lambda profile: (NotebookJob("lambda_study", "lambda_study", {}, ("working-ewc",)),)),
    Chapter("working_ewc", (PROFILE, RESULTS_DIR, REFERENCE_DIR, MAX_PARALLEL, TRAIN_MISSING),
            lambda profile: (NotebookJob("working_ewc", "working_ewc", {}, ("working-ewc",)),)),
    Chapter("followup", (PROFILE, RESULTS_DIR, REFERENCE_DIR, FOLLOWUP_DIR, MAX_PARALLEL, TRAIN_MISSING),
            lambda profile: (NotebookJob("followup", "followup", {}, ("followup",)),)),
    Chapter("ewc_frontier", (PROFILE, RESULTS_DIR, REFERENCE_DIR, MAX_PARALLEL, TRAIN_MISSING),
            lambda profile: (NotebookJob(
                "ewc_frontier", "ewc_frontier", {}, ("ewc-frontier",),
                read_globs=(f"results/{profile}/derived/forgetting/lambda/*/*/*.csv",
                            f"results/{profile}/derived/private-normaliser/lambda/*/*/*.csv")),)),
    Chapter("performance", (
        PROFILE, RESULTS_DIR,
        Parameter("raw_steps", int, 3000, "steps of each raw environment-rate timing"),
        TRAIN_MISSING,
        Parameter("benchmark_file", str, None, "a benchmark JSON to show (default: the newest committed)")),
        lambda profile: (NotebookJob(
            "performance", "performance", {}, ("paper",),
            read_globs=("benchmarks/results/*core.json", "benchmarks/results/*core-levers.json",
                        "benchmarks/results/*core-grid-layout*.json",
                        "results/paper/*/*/*/*/progress.csv",
                        "results/quick/study/*/*/*/progress.csv")),)),
    Chapter("validation", (
        Parameter("results_dir", str, None,
                  "the paper study's results, whatever the profile (default results/paper)"),
        REFERENCE_DIR,
        Parameter("ablations_dir", str, None, "the ablation runs (default results/validation-ablations)"),
        Parameter("epochs", int, 50, "epochs compared (the first task)")),
        lambda profile: (NotebookJob(
            "validation", "validation",
            read_globs=("results/paper/study/*/*/*/progress.csv",
                        "results/validation-ablations/*/*/*/*/progress.csv",
                        "results/ablations/ewc_anchor-frozen/paper/*/*/*/*/progress.csv",
                        "benchmarks/results/*-simulator-parity.json")),)),
)})
"""Every executed chapter, by notebook name, in the order the book executes them."""


def notebook_jobs(profile: str) -> list[NotebookJob]:
    """Every execution the book makes for ``profile``, chapter by chapter."""
    return [job for chapter in CHAPTERS.values() for job in chapter.jobs(profile)]


def book_studies(profile: str) -> tuple[str, ...]:
    """The studies the book trains for ``profile``: every chapter's, with the studies they
    read, in the registry's order."""
    return with_reads([name for job in notebook_jobs(profile) for name in job.studies])


def defaults(notebook: str) -> dict[str, Any]:
    """The notebook's parameters at their defaults (what its ``parameters`` cell assigns)."""
    return {p.name: p.default for p in CHAPTERS[notebook].parameters}


def check(notebook: str, namespace: Mapping[str, Any]) -> None:
    """Check the notebook's parameters as they are in ``namespace`` (its ``globals()``), failing
    in its first cell with a message naming the bad one."""
    for parameter in CHAPTERS[notebook].parameters:
        parameter.check(namespace[parameter.name])


def takes(notebook: str, parameter: Parameter) -> bool:
    """Whether the notebook declares ``parameter`` itself (not only one of the same name: the
    validation chapter's ``results_dir`` is always the paper study's)."""
    return any(p is parameter for p in CHAPTERS[notebook].parameters)
