"""The authors' follow-up study, rerun here: its new agents on the paper's sequence.

The follow-up (:data:`safecl.followup.CITATION`) runs the first paper's HalfCheetah and Ant
sequence with more agents. Those both studies share (PPO, CPO, PPO-Lag, PPO+EWC, Safe EWC) are
the paper and working-EWC studies' runs; this study trains the rest, one stage:

- **CPPO-PID** (the PID Lagrangian), both robots;
- **CF-EWC as the authors ran it**: PPO+EWC with the cost-weighted Fisher
  (``ewc_fisher = "cost-weighted"``), their attached anchors (``ewc_anchor = "live"``, whose
  penalty has no gradient) and their tuned lambda (:data:`safecl.followup.TUNED_LAMBDA`), both
  robots;
- **CF-EWC with the working EWC**: the same Fisher with frozen anchors at the EWC frontier's
  choice (:mod:`safecl.studies.frontier_scale`: its settings, and on Ant its learned-task gate),
  both robots, once the frontier has recorded its choice;
- **replay PPO** (a reservoir of past transitions mixed into each minibatch), HalfCheetah. Its
  checkpoint holds the reservoir (hundreds of MB at paper scale), which the repository does not
  keep (``.gitignore``): a replay run stopped in one session resumes only on the machine that
  wrote it, so it is best started where it can finish.

Seeds: the profile's (five at paper scale, the follow-up's analysed seeds 0-4).
"""

from __future__ import annotations

from typing import Any, Sequence

from safecl.followup import TUNED_LAMBDA
from safecl.grid.specs import DEFAULT_SEEDS, RunSpec, study_specs
from safecl.study import ROBOTS

NAME = "followup"
"""The study's name (``safecl grid --study followup``)."""

CF_EWC = {"algo": "ppo-ewc", "ewc_fisher": "cost-weighted"}
"""CF-EWC in our terms: PPO+EWC whose Fisher weights each sample by 1 / (1 + its cost)."""

REPLAY_ROBOTS: tuple[str, ...] = ("halfcheetah",)
"""The robots replay PPO runs on (the follow-up reports it on HalfCheetah)."""

ROWS: tuple[str, ...] = ("cppo-pid", "cf-ewc-authors", "cf-ewc-working", "replay-ppo")
"""The study's agents, in the order each robot trains them."""


def _specs(profile: str, robot: str, algo: str, seeds: Sequence[int], name: str,
           **settings) -> list[RunSpec]:
    made = study_specs(profile, (robot,), (algo,), seeds, **settings)
    return [RunSpec(f"followup/{robot}/{name}/seed{s.config.seed}", s.config, s.group) for s in made]


def row_runs(profile: str, robot: str, row: str, choice: Sequence[Any] | None,
             seeds: Sequence[int] | None = None, **overrides) -> list[RunSpec]:
    """The runs of one of :data:`ROWS` on ``robot`` (none where it does not run there, or while
    it waits for the frontier's ``choice``)."""
    from safecl.studies import frontier_scale as FS

    seeds = DEFAULT_SEEDS[profile] if seeds is None else tuple(seeds)
    if row == "cppo-pid":
        return _specs(profile, robot, "cppo-pid", seeds, row, **overrides)
    if row == "cf-ewc-authors":
        lam, _trials = TUNED_LAMBDA[robot]
        return _specs(profile, robot, CF_EWC["algo"], seeds, row, **{
            "ewc_fisher": CF_EWC["ewc_fisher"], "ewc_anchor": "live", "ewc_lambda": lam, **overrides})
    if row == "cf-ewc-working":
        if choice is None:
            return []
        return _specs(profile, robot, CF_EWC["algo"], seeds, row, **{
            **FS.choice_settings(choice, robot), "ewc_fisher": CF_EWC["ewc_fisher"], **overrides})
    if row == "replay-ppo":
        return _specs(profile, robot, "replay-ppo", seeds, row, **overrides) if robot in REPLAY_ROBOTS else []
    raise ValueError(f"unknown row {row!r} of the {NAME} study; choose from {', '.join(ROWS)}")


def agent_runs(profile: str, choice: Sequence[Any] | None, robots: Sequence[str] = ROBOTS,
               seeds: Sequence[int] | None = None, **overrides) -> list[RunSpec]:
    """Every run of the study, robot by robot (HalfCheetah first), row by row."""
    return [spec for robot in robots for row in ROWS
            for spec in row_runs(profile, robot, row, choice, seeds, **overrides)]
