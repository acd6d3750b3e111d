"""The registered studies, each one :class:`~safecl.studies.base.Study`: :data:`STUDIES`.

============== =====================================================================================
study          its stages (and its rule)
============== =====================================================================================
``paper``      ``study``: the paper's agents on the 8-visit sequence, robots x algorithms x seeds;
               ``lambda``: its lambda study (PPO+EWC, HalfCheetah nominal then back, seed 0)
``working-ewc`` ``lambda``: the lambda study with an EWC that trains, over three seeds (rule:
               lambda*, :func:`~safecl.studies.working_ewc.decide_lambda`); ``agents``: PPO+EWC,
               Safe EWC, PPO, PPO-Lag, PPO-Lag+EWC on the paper's sequence, the EWC agents at lambda*
``ewc-frontier`` ``points``: three arms of EWC over decades of lambda (rule: the chosen point,
               :func:`~safecl.studies.ewc_frontier.decide_point`); ``references``: CPO on the
               same two tasks; ``agents``: the chosen EWC on the paper's sequence
               (:mod:`~safecl.studies.frontier_scale`)
``followup``   ``agents``: the follow-up's new agents (CPPO-PID, CF-EWC with either anchor, replay
               PPO; :mod:`~safecl.studies.followup`); the working CF-EWC waits for the frontier
============== =====================================================================================

A new study is one more entry here: its stages' run functions (where its specs are built) and,
if it chooses something, its rule.
"""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType
from typing import Mapping, Sequence

from safecl.grid.specs import RunSpec
from safecl.studies.base import Rule, Stage, Study
from safecl.studies.choices import read_choice
from safecl.study import ROBOTS


def _paper_runs(profile: str, results: Path, robots: Sequence[str] = ROBOTS,
                algos: Sequence[str] | None = None, seeds: Sequence[int] | None = None,
                **overrides) -> list[RunSpec]:
    from safecl.grid.specs import study_specs

    return study_specs(profile, robots, algos, seeds, **overrides)


def _paper_lambda_runs(profile: str, results: Path, robots=None, algos=None, seeds=None,
                       **overrides) -> list[RunSpec]:
    from safecl.grid.specs import lambda_specs

    return lambda_specs(profile, **overrides)


def _paper_order(specs: list[RunSpec]) -> list[RunSpec]:
    from safecl.grid.specs import run_order

    return run_order(specs)


def _working_lambda_runs(profile: str, results: Path, robots=None, algos=None, seeds=None,
                         **overrides) -> list[RunSpec]:
    from safecl.studies import working_ewc as W

    return W.lambda_runs(profile, **overrides)


def lambda_star(results: str | Path) -> float | None:
    """The working-EWC study's lambda* as recorded in ``results`` (None before its lambda runs
    have all finished)."""
    from safecl.studies import working_ewc as W

    choice = read_choice(results, W.NAME)
    return None if choice is None else float(choice.value)


def _working_agent_runs(profile: str, results: Path, robots: Sequence[str] = ROBOTS,
                        algos: Sequence[str] | None = None, seeds: Sequence[int] | None = None,
                        **overrides) -> list[RunSpec]:
    from safecl.studies import working_ewc as W

    return W.agent_runs(profile, robots, algos or W.AGENTS, seeds,
                        lambda_star=lambda_star(results), **overrides)


def _decide_lambda(specs: Sequence[RunSpec], results: Path):
    from safecl.studies import working_ewc as W

    return W.decide_lambda(specs, results)


def _frontier_runs(profile: str, results: Path, robots=None, algos=None,
                   seeds: Sequence[int] | None = None, **overrides) -> list[RunSpec]:
    from safecl.studies import ewc_frontier as F

    return F.frontier_runs(profile, seeds, **overrides)


def _frontier_reference_runs(profile: str, results: Path, robots=None, algos=None,
                             seeds: Sequence[int] | None = None, **overrides) -> list[RunSpec]:
    from safecl.studies import ewc_frontier as F

    return F.reference_runs(profile, seeds, **overrides)


def frontier_choice(results: str | Path) -> list | None:
    """The EWC frontier's chosen point ``[arm, lambda]`` as recorded in ``results`` (None before
    its points have all finished)."""
    from safecl.studies import ewc_frontier as F

    choice = read_choice(results, F.NAME)
    return None if choice is None else list(choice.value)


def _frontier_agent_runs(profile: str, results: Path, robots=None, algos=None,
                         seeds: Sequence[int] | None = None, **overrides) -> list[RunSpec]:
    from safecl.studies import frontier_scale as FS

    return FS.agent_runs(profile, frontier_choice(results), results, seeds, **overrides)


def _followup_runs(profile: str, results: Path, robots: Sequence[str] = ROBOTS, algos=None,
                   seeds: Sequence[int] | None = None, **overrides) -> list[RunSpec]:
    from safecl.studies import followup as FU

    return FU.agent_runs(profile, frontier_choice(results), robots, seeds, **overrides)


def _decide_point(specs: Sequence[RunSpec], results: Path):
    from safecl.studies import ewc_frontier as F

    return F.decide_point(specs, results)


_EWC_FIELDS = ("ewc_anchor", "ewc_lambda", "algo", "seed", "tasks", "eval_every")

STUDIES: Mapping[str, Study] = MappingProxyType({s.name: s for s in (
    Study("paper", "The paper's study", (
        Stage("study", _paper_runs, "the paper's agents on its 8-visit sequence"),
        Stage("lambda", _paper_lambda_runs, "its lambda study (PPO+EWC, nominal then back)")),
        selection=("robots", "algos", "seeds"), order=_paper_order),
    Study("working-ewc", "The study with an EWC that trains", (
        Stage("lambda", _working_lambda_runs, "the lambda study with frozen anchors, 3 seeds"),
        Stage("agents", _working_agent_runs, "the agents on the paper's sequence, EWC at lambda*")),
        rule=Rule("lambda", _decide_lambda, "safecl.studies.working_ewc.choose_lambda"),
        reads=("paper",), selection=("robots", "algos", "seeds"), fixed_fields=_EWC_FIELDS),
    Study("ewc-frontier", "The EWC frontier", (
        Stage("points", _frontier_runs, "three arms of EWC over decades of lambda"),
        Stage("references", _frontier_reference_runs, "CPO on the same two tasks and seeds, "
              "a reference point"),
        Stage("agents", _frontier_agent_runs, "the chosen EWC on the paper's sequence: "
              "HalfCheetah PPO+EWC and Safe EWC, an Ant pilot, Ant in full if it learns")),
        rule=Rule("points", _decide_point, "safecl.studies.ewc_frontier.choose_point"),
        selection=("seeds",),
        fixed_fields=_EWC_FIELDS + ("robot", "obs_normalizer", "ewc_params", "ewc_learned_return")),
    Study("followup", "The follow-up's agents", (
        Stage("agents", _followup_runs, "the follow-up's new agents: CPPO-PID, CF-EWC (the authors' "
              "and the working EWC), replay PPO"),),
        reads=("paper", "working-ewc", "ewc-frontier"), selection=("robots", "seeds"),
        fixed_fields=_EWC_FIELDS + ("robot", "obs_normalizer", "ewc_params", "ewc_learned_return",
                                    "ewc_fisher")),
)})
"""Every study, by name: what ``safecl grid --study`` trains, what the book's chapters read."""

STUDY_NAMES: tuple[str, ...] = tuple(STUDIES)


def get_study(name: str) -> Study:
    """The study called ``name``; a one-line error naming the others."""
    try:
        return STUDIES[name]
    except KeyError:
        raise ValueError(f"unknown study {name!r}; choose from {', '.join(STUDY_NAMES)}") from None
