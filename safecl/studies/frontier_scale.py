"""The EWC frontier's choice at the paper's scale: the study's second stage, ``agents``.

The frontier's rule (:func:`safecl.studies.ewc_frontier.choose_point`) picks one EWC (an arm and
a lambda) on the lambda study's two-task protocol. This stage trains that EWC on the paper's
8-visit sequence, so that its forgetting, cost and final reward sit beside the paper's agents:

1. **HalfCheetah**: PPO+EWC and Safe EWC at the choice (frozen anchors, the arm's settings), the
   profile's seeds (five at paper scale), every visit consolidated, as the frontier ran it.
2. **An Ant pilot**: PPO+EWC at the choice with the learned-task gate
   (``ewc_learned_return = ANT_LEARNED_RETURN``), seeds :data:`PILOT_SEEDS`. On Ant, PPO's first
   nominal visit ends near a random policy, so without the gate the first anchor holds an
   unlearned actor (the working-EWC study's Ant runs stay within 0.004 of it).
3. **Ant at full size**, only if the pilot learns by :func:`pilot_verdict` (the criterion below,
   committed before the pilot ran): PPO+EWC on the remaining seeds and Safe EWC on all of them,
   both with the gate.

The runs the working-EWC study made at its lambda* (the near-frozen EWC) are a separate arm
and stay as they are: a different ``ewc_lambda`` is a different config, so a different folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from safecl import columns as C
from safecl import metrics as M
from safecl.grid.specs import DEFAULT_SEEDS, RunSpec, study_specs

HALFCHEETAH_AGENTS: tuple[str, ...] = ("ppo-ewc", "safe-ewc")
"""The agents trained at the choice on HalfCheetah (and on Ant once the pilot learns)."""

PILOT_AGENT = "ppo-ewc"
PILOT_SEEDS: dict[str, tuple[int, ...]] = {"smoke": (0,), "quick": (0,), "paper": (0, 1, 2)}
"""The Ant pilot's seeds per profile."""

# ---------------------------------------------------------------------------------------------
# The Ant gate and the pilot's criterion, both written before any pilot run started.
#
# The gate: a visit is consolidated only if the training return (Metrics/EpRet) of its last
# epoch is at least ANT_LEARNED_RETURN. The committed Ant PPO runs (seeds 0-4) end their first
# nominal visit at 8-29 (a policy that has not learnt to walk) and every later visit at 1016 or
# more; the gate sits at half of where PPO's second visit ends, far from both.
#
# The criterion: the pilot learns when the mean over its seeds of the final nominal return (the
# deterministic evaluation at the end of the run, whose last visit is nominal) is at least
# PILOT_SHARE of PPO's on the same seeds (the working-EWC study's PPO runs). The near-frozen EWC
# (lambda 5, no gate) scores 88-574 there against PPO's 4292-5642.
# ---------------------------------------------------------------------------------------------

ANT_LEARNED_RETURN = 500.0
"""The Ant gate: the least training return of a visit's last epoch that EWC consolidates."""
PILOT_SHARE = 0.5
"""The share of PPO's final nominal return the pilot must reach to count as learning."""


GATED_ROBOTS: tuple[str, ...] = ("ant",)
"""The robots whose runs at the choice take the learned-task gate."""


def choice_settings(choice: Sequence[Any], robot: str | None = None) -> dict[str, Any]:
    """The config fields of the frontier's choice ``[arm, lambda]`` on ``robot``: the arm's
    settings, its lambda and frozen anchors (the penalty that trains), and on a robot of
    :data:`GATED_ROBOTS` the gate. Every run at the choice, of this stage or another study's,
    takes its settings from here."""
    from safecl.studies import ewc_frontier as F

    arm, lam = choice
    settings = {**F.get_arm(arm).settings, "ewc_anchor": "frozen", "ewc_lambda": float(lam)}
    if robot in GATED_ROBOTS:
        settings["ewc_learned_return"] = ANT_LEARNED_RETURN
    return settings


def _specs(profile: str, robot: str, algo: str, seeds: Sequence[int], settings: dict,
           **overrides) -> list[RunSpec]:
    made = study_specs(profile, (robot,), (algo,), tuple(seeds), **{**settings, **overrides})
    return [RunSpec(f"frontier-agents/{s.name}", s.config, s.group) for s in made]


def pilot_runs(profile: str, choice: Sequence[Any], **overrides) -> list[RunSpec]:
    """The Ant pilot: PPO+EWC at ``choice`` with the gate, seeds :data:`PILOT_SEEDS`."""
    return _specs(profile, "ant", PILOT_AGENT, PILOT_SEEDS[profile], choice_settings(choice, "ant"),
                  **overrides)


def pilot_controls(profile: str, **overrides) -> list[RunSpec]:
    """The pilot's yardstick: PPO on Ant over the pilot's seeds (the working-EWC study's runs)."""
    return study_specs(profile, ("ant",), ("ppo",), PILOT_SEEDS[profile], **overrides)


def final_nominal(run: M.Run) -> float:
    """A run's final nominal return: its deterministic evaluation on nominal at its last epoch
    (NaN if that epoch has none)."""
    column = C.eval_return_column("nominal")
    if column not in run.progress:
        return float("nan")
    return float(run.progress[column].iloc[-1])


def learns(pilot: Sequence[float], control: Sequence[float]) -> dict[str, Any]:
    """The criterion on the pilot's and the control's final nominal returns (one per seed):
    ``learns`` (the pilot's mean is at least :data:`PILOT_SHARE` of the control's), with the
    means and the bar."""
    pilot_mean, control_mean = float(np.mean(pilot)), float(np.mean(control))
    bar = PILOT_SHARE * control_mean
    return {"learns": bool(pilot_mean >= bar), "pilot": pilot_mean, "control": control_mean,
            "bar": bar, "pilot_seeds": [float(x) for x in pilot],
            "control_seeds": [float(x) for x in control]}


def pilot_verdict(profile: str, choice: Sequence[Any], results: str | Path,
                  **overrides) -> dict[str, Any] | None:
    """:func:`learns` on the finished pilot and control runs in ``results``; None until every
    one of them has finished."""
    from safecl.runfolder import run_status

    pilot, control = pilot_runs(profile, choice, **overrides), pilot_controls(profile, **overrides)
    folders = [s.folder(results) for s in pilot + control]
    if not all(f.is_dir() and run_status(f)["state"] == "finished" for f in folders):
        return None
    returns = [final_nominal(M.load_run(f)) for f in folders]
    return learns(returns[:len(pilot)], returns[len(pilot):])


def agent_runs(profile: str, choice: Sequence[Any] | None, results: str | Path,
               seeds: Sequence[int] | None = None, **overrides) -> list[RunSpec]:
    """The stage's runs in the order they train: HalfCheetah PPO+EWC, the Ant pilot, HalfCheetah
    Safe EWC, then (once :func:`pilot_verdict` says the pilot learns) Ant PPO+EWC on the other
    seeds and Ant Safe EWC, each on those of ``seeds`` it has (the pilot too; its verdict reads
    all of its seeds). None while the frontier has made no choice."""
    if choice is None:
        return []
    seeds = DEFAULT_SEEDS[profile] if seeds is None else tuple(seeds)
    settings = choice_settings(choice, "halfcheetah")
    ppo_ewc, safe_ewc = (_specs(profile, "halfcheetah", algo, seeds, settings, **overrides)
                         for algo in HALFCHEETAH_AGENTS)
    pilot = [spec for spec in pilot_runs(profile, choice, **overrides) if spec.config.seed in seeds]
    specs = ppo_ewc + pilot + safe_ewc
    verdict = pilot_verdict(profile, choice, results, **overrides)
    if verdict is not None and verdict["learns"]:
        gated = choice_settings(choice, "ant")
        rest = [seed for seed in seeds if seed not in PILOT_SEEDS[profile]]
        specs += _specs(profile, "ant", PILOT_AGENT, rest, gated, **overrides)
        specs += _specs(profile, "ant", "safe-ewc", seeds, gated, **overrides)
    return specs


def chosen_label(algo: str, choice: Sequence[Any], robot: str | None = None,
                 name: str | None = None) -> str:
    """The book's name of an agent trained at the frontier's ``choice`` on ``robot`` (its lambda
    in the label, beside the working-EWC study's rows at lambda*; the gate named on a robot of
    :data:`GATED_ROBOTS`); ``name`` replaces the algorithm's label (CF-EWC is PPO+EWC's
    algorithm with another Fisher)."""
    from safecl.algorithms import ALGORITHMS
    from safecl.metrics.labels import WORKING_EWC
    from safecl.studies import ewc_frontier as F

    arm, lam = choice
    where = "" if arm == F.CONTROL[0] else f", {F.get_arm(arm).label}"
    return (f"{name or ALGORITHMS[algo].label}, {WORKING_EWC}{where}, lambda {float(lam):g}"
            + (", learned-task gate" if robot in GATED_ROBOTS else ""))


def near_frozen_label(algo: str, lambda_star: float) -> str:
    """The book's name of an EWC agent of the working-EWC study, at its lambda* (the near-frozen
    arm), in the same words as :func:`chosen_label`."""
    from safecl.algorithms import ALGORITHMS
    from safecl.metrics.labels import WORKING_EWC

    return f"{ALGORITHMS[algo].label}, {WORKING_EWC}, lambda {lambda_star:g}"


def row_specs(profile: str, robot: str, choice: Sequence[Any] | None, lambda_star: float | None,
              results: str | Path) -> dict[str, list[RunSpec]]:
    """``{row label: specs}`` of one robot for the chapter's paper-scale tables: CPO (the paper
    study's), PPO (the working-EWC study's), each EWC agent at the working-EWC study's lambda*
    (the near-frozen arm) and at the frontier's choice (this stage). A row with no run yet, or
    waiting for a choice, is left out."""
    from safecl.algorithms import ALGORITHMS
    from safecl.studies import working_ewc as W

    rows = {ALGORITHMS[algo].label: study_specs(profile, (robot,), (algo,)) for algo in ("cpo", "ppo")}
    chosen = agent_runs(profile, choice, results) if choice is not None else []
    for algo in HALFCHEETAH_AGENTS:
        if lambda_star is not None:
            rows[near_frozen_label(algo, lambda_star)] = W.agent_runs(
                profile, (robot,), (algo,), lambda_star=lambda_star)
        mine = [s for s in chosen if s.config.robot == robot and s.config.algo == algo]
        if mine:
            rows[chosen_label(algo, choice, robot)] = mine
    return rows
