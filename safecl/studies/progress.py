"""How far a study is: :func:`study_progress`, the one count the grid, the chapters and the first
page all show.

A study's runs are those its stages list now (:meth:`Study.runs <safecl.studies.base.Study.runs>`):
a stage that waits for the study's choice lists none until it is made, and the count says so.
Run-hours are the wall seconds the runs' logs record (``Time/Total`` summed); a run forked from
another run of the same study counts only the epochs it trained itself, its first ones being its
source's, counted there.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from safecl import columns as C
from safecl.runfolder import CorruptFileError, RunFolder
from safecl.grid.specs import unique_specs


def logged_seconds(folder: Path, counted: frozenset[str] = frozenset()) -> float:
    """The wall seconds a run's epochs took, its log's ``Time/Total`` summed (0 without a log);
    for a fork of a run whose hash is in ``counted``, only after the epoch it copied
    (``forked_from`` in its ``config.json``)."""
    run = RunFolder(folder)
    try:
        log = run.progress(columns=[C.EPOCH, C.TIME_TOTAL])
    except (FileNotFoundError, CorruptFileError):
        return 0.0
    copied = 0
    if run.config_path.exists():
        source = run.document().get("forked_from") or {}
        if source.get("config_hash") in counted:
            copied = int(source.get("epoch", 0))
    return float(log.loc[log[C.EPOCH] > copied, C.TIME_TOTAL].sum())


@dataclass(frozen=True)
class StudyProgress:
    """A study's runs counted by state, and the run-hours they took."""

    study: str
    title: str
    total: int
    finished: int
    partial: int
    waiting: tuple[str, ...]
    """The stages that list no run yet because they wait for the study's choice."""
    run_hours: float

    @property
    def missing(self) -> int:
        return self.total - self.finished - self.partial

    @property
    def complete(self) -> bool:
        return self.finished == self.total and not self.waiting

    def line(self) -> str:
        """One line: ``"41 of 81 runs finished (2 partial, 38 not started); 63.2 run-hours"``."""
        rest = [f"{n} {what}" for n, what in ((self.partial, "partial"), (self.missing, "not started")) if n]
        text = f"{self.finished} of {self.total} runs finished" + (f" ({', '.join(rest)})" if rest else "")
        if self.waiting:
            text += f"; the {', '.join(self.waiting)} stage waits for the study's choice"
        return text + f"; {self.run_hours:.1f} run-hours"

    def banner(self) -> str:
        """A warning that the study is unfinished (empty when it is complete), as the HTML of the
        book's admonitions: a notebook's Markdown output is CommonMark, which passes HTML through
        but knows no directives."""
        if self.complete:
            return ""
        from html import escape

        return ('<div class="admonition warning"><p class="admonition-title">Unfinished study</p>'
                f"<p><strong>{escape(self.title)} is unfinished</strong>: {escape(self.line())}. What "
                "follows is computed from the finished runs only, and may change as the others "
                "finish.</p></div>")


def study_progress(study, profile: str, results: str | Path) -> StudyProgress:
    """The count of ``study``'s runs in ``results`` (every stage's, each run once); ``study`` a
    :class:`~safecl.studies.base.Study`."""
    from safecl.runfolder import run_status

    results = Path(results)
    stages = study.stage_runs(profile, results)
    specs = unique_specs(stages.values())
    counted = frozenset(spec.hash for spec in specs)
    states = [run_status(spec.folder(results))["state"] for spec in specs]
    seconds = sum(logged_seconds(spec.folder(results), counted) for spec in specs)
    waiting = tuple(name for name, specs in stages.items() if not specs and study.rule is not None
                    and study.stage_names.index(name) > study.stage_names.index(study.rule.stage))
    return StudyProgress(study.name, study.title, len(states), states.count("finished"),
                         sum(s in ("running", "failed") for s in states), waiting, seconds / 3600)
