"""The studies: each one registered object that names its runs, its stages and its choice.

- :mod:`.base`: :class:`Study` (its stages, its rule, :meth:`~Study.train` stage by stage,
  :meth:`~Study.open` for a chapter), :class:`StudyRuns`;
- :mod:`.choices`: a study's choice written into its results folder
  (``<results>/choices/<study>.json``), e.g. the working-EWC study's lambda*;
- :mod:`.registry`: :data:`STUDIES`, every study by name;
- :mod:`.progress`: how far a study is, the one count every reader shows.

The grid's ``--study``, the book's runs, the chapters and the tests read the registry; a notebook
names its study and gets its runs from :func:`open_study`, building no run spec itself.
"""

from __future__ import annotations

from pathlib import Path

from safecl.studies.base import Rule, Stage, Study, StudyRuns
from safecl.studies.choices import Choice, choice_path, read_choice, write_choice
from safecl.studies.registry import STUDIES, STUDY_NAMES, frontier_choice, get_study, lambda_star

__all__ = ["STUDIES", "STUDY_NAMES", "Choice", "Rule", "Stage", "Study", "StudyRuns",
           "choice_path", "frontier_choice", "get_study", "lambda_star", "open_study", "read_choice",
           "write_choice"]


def open_study(name: str, profile: str, results: str | Path, train: bool = False,
               max_parallel: int | None = None, **selection) -> StudyRuns:
    """A chapter's one call: the study ``name``'s runs in ``results`` (of the robots or seeds
    ``selection`` names, where the study takes them: :attr:`Study.selection`), after training
    what is missing, with the studies it reads, when ``train`` is true (a papermill rerun that
    asks for it; the book has trained them before any notebook runs)."""
    study = get_study(name)

    def run(specs):
        from safecl.grid.backends import run_grid, summarize

        outcomes = run_grid(specs, results, max_parallel=max_parallel, report=None)
        if any(o.state == "failed" for o in outcomes):
            raise RuntimeError("some runs failed:\n" + summarize(outcomes))
        return outcomes

    if train:
        for other in study.reads:
            get_study(other).train(profile, results, run)
    return study.open(profile, results, train=train, run=run, **selection)
