"""What a study is: :class:`Study`, its :class:`Stage` s and its :class:`Rule`.

A study is a named list of runs trained in stages, and what it derives from them:

- a **stage** is a function ``(profile, results, **selection) -> [RunSpec]`` (the runs of one
  profile, and of the robots, algorithms or seeds a grid call selects); a later stage may depend
  on a choice an earlier one led to (the working-EWC agents train at lambda*, which the lambda
  stage decides), and then it reads that choice from the results folder;
- a **rule** turns the finished runs of one stage into a :class:`~safecl.studies.choices.Choice`,
  written into the results folder (:meth:`Study.derive`) once every run it reads has finished.

:meth:`Study.train` trains stage by stage and derives in between, so whoever trains a study (the
grid, the book, a papermill rerun of a chapter) trains the same runs in the same order. A chapter
names its study and gets its runs from :meth:`Study.open` (:class:`StudyRuns`): it builds no run
spec and applies no rule.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from safecl.grid.specs import RunSpec, unique_specs
from safecl.studies.choices import Choice, make_choice, read_choice, write_choice

StageRuns = Callable[..., list[RunSpec]]
"""``(profile, results, **selection) -> [RunSpec]``: one stage's runs."""

Decision = tuple[Any, Mapping[str, Any]]
"""What a rule's function returns: the choice's value and its details."""


@dataclass(frozen=True)
class Stage:
    """One stage of a study: its name (what ``--stages`` selects) and its runs."""

    name: str
    runs: StageRuns
    what: str = ""
    """One line: what the stage trains (``safecl grid --help`` lists it)."""


@dataclass(frozen=True)
class Rule:
    """How a study decides its choice from one stage's finished runs.

    ``decide(specs, results)`` applies the rule to the finished runs of ``specs`` (those not
    finished are left out) and returns ``(value, details)``, or None when too few have finished
    for the rule to say anything.
    """

    stage: str
    decide: Callable[[Sequence[RunSpec], Path], Decision | None]
    name: str
    """The rule's function by its dotted name (recorded with the choice)."""


@dataclass(frozen=True)
class Study:
    """A registered study (:data:`safecl.studies.STUDIES`)."""

    name: str
    title: str
    stages: tuple[Stage, ...]
    rule: Rule | None = None
    reads: tuple[str, ...] = ()
    """Other studies whose runs this study's chapter reads beside its own (trained with it)."""
    selection: tuple[str, ...] = ()
    """The selections a grid call may make (``robots``, ``algos``, ``seeds``), as the stages'
    functions take them."""
    fixed_fields: tuple[str, ...] = ()
    """Config fields the study sets itself, which ``--set`` may not change."""
    order: Callable[[list[RunSpec]], list[RunSpec]] | None = None
    """The order to train the runs of stages trained together in (default: stage by stage)."""

    @property
    def stage_names(self) -> tuple[str, ...]:
        return tuple(stage.name for stage in self.stages)

    def stage(self, name: str) -> Stage:
        for stage in self.stages:
            if stage.name == name:
                return stage
        raise ValueError(f"unknown stage {name!r} of the {self.name} study; choose from "
                         f"{', '.join(self.stage_names)}")

    def stage_runs(self, profile: str, results: str | Path, stages: Sequence[str] | None = None,
                   **selection) -> dict[str, list[RunSpec]]:
        """``{stage: runs}``, in stage order (by default every stage). A stage that waits for
        a choice not made yet has none."""
        names = self.stage_names if stages is None else tuple(self.stage(s).name for s in stages)
        return {name: list(self.stage(name).runs(profile, Path(results), **selection))
                for name in self.stage_names if name in names}

    def runs(self, profile: str, results: str | Path, stages: Sequence[str] | None = None,
             **selection) -> list[RunSpec]:
        """Every run of the study's stages, each once (a run two stages share is listed at the
        first), in the order they train."""
        return unique_specs(self.stage_runs(profile, results, stages, **selection).values())

    # --- the choice -----------------------------------------------------------------------

    def recorded_choice(self, results: str | Path) -> Choice | None:
        """The choice written into ``results`` (None before the rule's runs have finished)."""
        return read_choice(results, self.name) if self.rule else None

    def decide(self, profile: str, results: str | Path) -> tuple[Choice | None, bool]:
        from safecl.runfolder import run_status

        specs = self.stage(self.rule.stage).runs(profile, results)
        finished = [s for s in specs if run_status(s.folder(results))["state"] == "finished"]
        decision = self.rule.decide(finished, results) if finished else None
        if decision is None:
            return None, False
        complete = len(finished) == len(specs)
        value, details = decision
        return make_choice(self.name, value, self.rule.name, tuple(s.hash for s in finished),
                           details, recorded=complete), complete

    def derive(self, profile: str, results: str | Path) -> Choice | None:
        """Apply the rule when every run it reads has finished and write the choice into
        ``results`` (unchanged when the file holds it already); returns it, or None (no rule,
        or runs still missing)."""
        if self.rule is None:
            return None
        choice, complete = self.decide(profile, results)
        if not complete:
            return None
        write_choice(results, choice)
        return choice

    def choice(self, profile: str, results: str | Path) -> Choice | None:
        """The recorded choice; else the rule applied to the runs finished so far, marked
        provisional (``recorded=False``); None when not even that can be said."""
        if self.rule is None:
            return None
        recorded = self.recorded_choice(results)
        if recorded is not None:
            return recorded
        choice, _ = self.decide(profile, results)
        return None if choice is None else Choice(**{**choice.__dict__, "recorded": False})

    # --- training -------------------------------------------------------------------------

    def train(self, profile: str, results: str | Path, run: Callable[[list[RunSpec]], list],
              stages: Sequence[str] | None = None, **selection) -> list:
        """Train the study with ``run`` (a list of specs -> outcomes) and derive its choice; the
        outcomes, in order.

        The stages up to the rule's are trained together (in :attr:`order`), then the choice is
        derived, then the later stages are listed and trained: a stage that waits for the
        choice gets it. Runs that ``run`` leaves unfinished stop nothing: the choice then waits,
        and so do the runs that need it.
        """
        names = self.stage_names if stages is None else tuple(self.stage(s).name for s in stages)
        cut = self.stage_names.index(self.rule.stage) + 1 if self.rule else len(self.stages)
        outcomes, seen = [], set()
        for group in (self.stages[:cut], self.stages[cut:]):
            specs = []
            for stage in group:
                if stage.name in names:
                    for spec in stage.runs(profile, Path(results), **selection):
                        if spec.hash not in seen:
                            seen.add(spec.hash)
                            specs.append(spec)
            if specs:
                outcomes += run(self.order(specs) if self.order else specs)
            if group and self.rule is not None and group[-1].name == self.rule.stage:
                self.derive(profile, results)
        return outcomes

    def open(self, profile: str, results: str | Path, train: bool = False,
             run: Callable[[list[RunSpec]], list] | None = None, **selection) -> StudyRuns:
        """The study's runs for a chapter (:class:`StudyRuns`; of the robots or seeds that
        ``selection`` names, as a grid call selects them), after training what is missing
        (with ``run``) when ``train`` is true: a papermill rerun that asks for it."""
        if train:
            if run is None:
                raise ValueError("open(train=True) needs a way to run the runs")
            self.train(profile, results, run, **selection)
        return StudyRuns(self, profile, Path(results),
                         self.stage_runs(profile, results, **selection), self.choice(profile, results))


@dataclass(frozen=True)
class StudyRuns:
    """A study's runs as a chapter reads them: its specs by stage and its choice."""

    study: Study
    profile: str
    results: Path
    stages: Mapping[str, list[RunSpec]] = field(default_factory=dict)
    choice: Choice | None = None

    @property
    def specs(self) -> list[RunSpec]:
        """Every run of every stage, each once, in stage order."""
        return unique_specs(self.stages.values())

    def progress(self):
        """How far the study is (:func:`safecl.studies.progress.study_progress`): the count
        ``safecl grid --status`` and the first page show too."""
        from safecl.studies.progress import study_progress

        return study_progress(self.study, self.profile, self.results)

    @property
    def choice_value(self) -> Any:
        """The recorded choice's value (None while it is not recorded)."""
        return self.choice.value if self.choice is not None and self.choice.recorded else None
