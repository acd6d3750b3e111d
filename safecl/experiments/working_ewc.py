"""The study with an EWC that trains: the paper's protocol with the penalty of its Eq. (EWC).

The authors' EWC anchors stay attached to the autograd graph, so the penalty
``lambda/2 * sum_i F_i (theta_i - theta*_i)^2`` has no gradient and their PPO+EWC trains as PPO.
This study reruns the paper's comparison with frozen anchors (``ewc_anchor = frozen``), where the
penalty pulls the actor towards its past solutions as Kirkpatrick et al. (2017) intend:

1. **lambda again.** The paper's lambda study (HalfCheetah, nominal then back, 1M steps each,
   evaluated on both tasks every epoch) over :data:`LAMBDAS` for seeds :data:`LAMBDA_SEEDS`,
   lambda* chosen by :func:`choose_lambda` (the rule, written before the new seeds ran).
2. **PPO+EWC and Safe EWC** with frozen anchors at lambda* (:data:`LAMBDA_STAR`).
3. **PPO** without EWC, the control.
4. **PPO-Lagrangian**, the standard safe-RL baseline, then **PPO-Lag+EWC** at lambda*.

Runs 1 reuse the paper study's lambda folders (``results/<profile>/lambda``: its seed-0 runs are
these runs); runs 2-4 live in ``results/<profile>/working-ewc/<robot>/<algo>/seed<k>-<hash>``.
CPO and the live-anchor agents are the paper study's own runs.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from safecl.experiments.grid import LAMBDAS as PAPER_LAMBDAS
from safecl.experiments.grid import RunSpec, lambda_specs, study_specs
from safecl.study import ROBOTS

NAME = "working-ewc"
"""The study's name (``safecl grid --study working-ewc``) and its runs' group folder."""

LAMBDAS: tuple[float, ...] = PAPER_LAMBDAS
"""The lambda grid: the paper's, extended past an end when the choice falls on it."""

LAMBDA_SEEDS: tuple[int, ...] = (0, 1, 2)
"""Seeds of the lambda study (the paper ran seed 0 only)."""

LAMBDA_STAR: float | None = None
"""lambda*, the rule's choice from the committed lambda runs (None until they are all finished;
``tests/experiments/test_working_ewc.py`` holds it equal to what :func:`choose_lambda` picks)."""

FINAL_EPOCHS = 5
"""The last epochs of the back visit whose evaluation returns are averaged into a run's final
return on each task (one epoch's 3 deterministic episodes are noisy)."""

AGENT_STAGES: tuple[tuple[str, bool], ...] = (
    ("ppo-ewc", True), ("safe-ewc", True), ("ppo", False), ("ppo-lag", False), ("ppo-lag-ewc", True),
)
"""The agents of stages 2-4 in the order they run, each with whether it needs lambda*."""

AGENTS: tuple[str, ...] = tuple(algo for algo, _ in AGENT_STAGES)
DEFAULT_SEEDS: tuple[int, ...] = (0, 1, 2, 3, 4)


def lambda_runs(profile: str, lambdas: Sequence[float] = LAMBDAS,
                seeds: Sequence[int] = LAMBDA_SEEDS, **overrides) -> list[RunSpec]:
    """Stage 1: the lambda study's runs, seed by seed (seed 0 first: the paper study's own)."""
    specs = []
    for seed in seeds:
        specs += [RunSpec(f"{spec.name} seed{seed}", spec.config, spec.group)
                  for spec in lambda_specs(profile, lambdas, seed=seed, **overrides)]
    return specs


def agent_runs(profile: str, robots: Sequence[str] = ROBOTS, algos: Sequence[str] = AGENTS,
               seeds: Sequence[int] = DEFAULT_SEEDS, lambda_star: float | None = LAMBDA_STAR,
               **overrides) -> list[RunSpec]:
    """Stages 2-4: the agents' runs on the paper's sequence, stage by stage and, within a stage,
    robot by robot. The EWC agents take frozen anchors at ``lambda_star``; while it is None they
    are left out (they cannot run before stage 1 has chosen it)."""
    for algo in algos:
        if algo not in AGENTS:
            raise ValueError(f"unknown agent {algo!r} of the {NAME} study; choose from {AGENTS}")
    specs = []
    for algo, needs_lambda in AGENT_STAGES:
        if algo not in algos or (needs_lambda and lambda_star is None):
            continue
        extra = {"ewc_anchor": "frozen", "ewc_lambda": float(lambda_star)} if needs_lambda else {}
        for robot in robots:
            specs += [RunSpec(spec.name, spec.config, NAME)
                      for spec in study_specs(profile, (robot,), (algo,), seeds, **{**extra, **overrides})]
    return specs


def waiting_for_lambda(algos: Sequence[str] = AGENTS, lambda_star: float | None = LAMBDA_STAR) -> tuple[str, ...]:
    """The agents of ``algos`` that wait for lambda* (none once it is chosen)."""
    return () if lambda_star is not None else tuple(a for a, needs in AGENT_STAGES if needs and a in algos)


# ---------------------------------------------------------------------------------------------
# The selection rule, fixed before the new seeds (1, 2) were run.
#
# A run's final return on a task is the mean deterministic evaluation return over the last
# FINAL_EPOCHS epochs of the back visit. Its score is the mean of its final nominal return (how
# well it remembers the first task) and its final back return (how well it learnt the second):
# the paper's balance between remembering and learning, with both tasks weighted equally (both
# are HalfCheetah returns on one scale). lambda* is the lambda whose mean score over the seeds is
# highest. How clear the choice is: the paired difference of scores between lambda* and the
# runner-up, seed by seed (the seeds of one lambda and another share their first task exactly),
# with a percentile bootstrap interval over seeds. When lambda* is the smallest or the largest
# lambda of the grid, the grid is extended past it and the rule applied again.
# ---------------------------------------------------------------------------------------------


def lambda_scores(finals: pd.DataFrame) -> pd.DataFrame:
    """Per lambda: the mean and std over seeds of the final nominal and back returns and of the
    score, with the seeds counted.

    ``finals``: one row per run with columns ``lambda``, ``seed``, ``nominal``, ``back`` (the
    final returns).
    """
    frame = finals.assign(score=(finals["nominal"] + finals["back"]) / 2)
    grouped = frame.groupby("lambda")
    table = grouped[["nominal", "back", "score"]].mean()
    table["score_std"] = grouped["score"].std(ddof=0)
    table["seeds"] = grouped["seed"].nunique()
    return table.sort_index()


def _paired_interval(diffs: np.ndarray, reps: int = 10_000, confidence: float = 0.95,
                     seed: int = 0) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    means = diffs[rng.integers(0, len(diffs), size=(reps, len(diffs)))].mean(axis=1)
    tail = (1 - confidence) / 2 * 100
    return float(np.percentile(means, tail)), float(np.percentile(means, 100 - tail))


def choose_lambda(finals: pd.DataFrame) -> dict:
    """Apply the rule to ``finals`` (as for :func:`lambda_scores`).

    Returns ``lambda_star``, ``runner_up``, ``margin`` (the mean paired score difference, lambda*
    minus runner-up), ``margin_ci`` (its 95% bootstrap interval over seeds), ``at_edge`` (lambda*
    is an end of the grid: extend it) and ``scores`` (the :func:`lambda_scores` table).
    """
    scores = lambda_scores(finals)
    if len(scores) < 2:
        raise ValueError("the rule compares at least two lambdas")
    ranked = scores["score"].sort_values(ascending=False, kind="stable")
    best, second = float(ranked.index[0]), float(ranked.index[1])
    wide = finals.assign(score=(finals["nominal"] + finals["back"]) / 2).pivot(
        index="seed", columns="lambda", values="score")
    paired = (wide[best] - wide[second]).dropna().to_numpy()
    interval = _paired_interval(paired) if len(paired) else (float("nan"), float("nan"))
    return {"lambda_star": best, "runner_up": second,
            "margin": float(paired.mean()) if len(paired) else float("nan"),
            "margin_ci": interval, "at_edge": best in (scores.index.min(), scores.index.max()),
            "scores": scores}


def final_returns(specs: Sequence[RunSpec], results) -> pd.DataFrame:
    """The final returns of the finished lambda runs among ``specs`` (in their folders under
    ``results``), one row per run as :func:`choose_lambda` reads them; unfinished runs are left
    out."""
    from pathlib import Path

    from safecl import columns as C
    from safecl.runfolder import is_finished_run

    rows = []
    for spec in specs:
        folder = spec.folder(Path(results))
        if not is_finished_run(folder):
            continue
        log = pd.read_csv(folder / "progress.csv").tail(FINAL_EPOCHS)
        rows.append({"lambda": spec.config.ewc_lambda, "seed": spec.config.seed,
                     "nominal": float(log[C.eval_return_column("nominal")].mean()),
                     "back": float(log[C.eval_return_column("back")].mean())})
    return pd.DataFrame(rows, columns=["lambda", "seed", "nominal", "back"])
