"""The study with an EWC that trains: the paper's protocol with the penalty of its Eq. (EWC).

The authors' EWC anchors stay attached to the autograd graph, so the penalty
``lambda/2 * sum_i F_i (theta_i - theta*_i)^2`` has no gradient and their PPO+EWC trains as PPO.
This study reruns the paper's comparison with frozen anchors (``ewc_anchor = frozen``), where the
penalty pulls the actor towards its past solutions as Kirkpatrick et al. (2017) intend:

1. **lambda again.** The paper's lambda study (HalfCheetah, nominal then back, 1M steps each,
   evaluated on both tasks every epoch) over :data:`LAMBDAS` for seeds :data:`LAMBDA_SEEDS`,
   lambda* chosen by :func:`choose_lambda` (the rule, written before the new seeds ran).
2. **PPO+EWC and Safe EWC** with frozen anchors at lambda*, which the study writes into its
   results folder once its lambda runs have finished (:func:`decide_lambda`, read back by the
   registry, :mod:`safecl.studies`).
3. **PPO** without EWC, the control.
4. **PPO-Lagrangian**, the standard safe-RL baseline, then **PPO-Lag+EWC** at lambda*.

What the chapter concludes from these runs (the questions, the control's test, the sentences)
is :mod:`safecl.analysis.working_ewc_verdicts`.

Every run lives where the grid keeps a run of its config, beside the paper study's runs and
never in their folders: stage 1 in ``results/<profile>/lambda`` (its seed-0 runs are the paper
study's lambda runs), stages 2-4 in ``results/<profile>/study/<robot>/<algo>/seed<k>-<hash>``,
where the config hash tells a frozen-anchor run from the paper study's live one. CPO and the
live-anchor agents are the paper study's own runs.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence

import pandas as pd

from safecl import metrics as M
from safecl import stats as S
from safecl.algorithms import ALGORITHMS, ewc_twin, uses_ewc
from safecl.grid.specs import RunSpec, lambda_specs, study_specs
from safecl.metrics.labels import AUTHORS_EWC, WORKING_EWC
from safecl.study import PAPER_LAMBDAS, ROBOTS

NAME = "working-ewc"
"""The study's name (``safecl grid --study working-ewc``)."""

LAMBDAS: tuple[float, ...] = PAPER_LAMBDAS
"""The lambda grid: the paper's, extended past an end when the choice falls on it."""

LAMBDA_SEEDS: dict[str, tuple[int, ...]] = {"smoke": (0,), "quick": (0,), "paper": (0, 1, 2)}
"""Seeds of the lambda study per profile: at paper scale three (the paper ran seed 0 only); the
small profiles keep their one seed, so their books train nothing new."""

FINAL_EPOCHS = 5
"""The last epochs of the back visit whose evaluation returns are averaged into a run's final
return on each task (one epoch's 3 deterministic episodes are noisy)."""

AGENT_STAGES: tuple[tuple[str, bool], ...] = (
    ("ppo-ewc", True), ("safe-ewc", True), ("ppo", False), ("ppo-lag", False), ("ppo-lag-ewc", True),
)
"""The agents of stages 2-4 in the order they run, each with whether it needs lambda*."""

AGENTS: tuple[str, ...] = tuple(algo for algo, _ in AGENT_STAGES)

FORKS: dict[str, str] = {algo: ewc_twin(algo) for i, algo in enumerate(AGENTS)
                         if uses_ewc(algo) and ewc_twin(algo) in AGENTS[:i]}
"""The agents whose runs start as forks of their twin without EWC, which an earlier stage runs
(PPO-Lag+EWC from PPO-Lag): the two compute the same until EWC first consolidates, so the twin's
runs keep their checkpoint of the epoch before (``keep_checkpoint``) and the EWC agent's runs
take their first epochs from it (:mod:`safecl.grid.fork`, held equal to runs from scratch
by ``tests/grid/test_fork.py``)."""


def lambda_runs(profile: str, lambdas: Sequence[float] = LAMBDAS,
                seeds: Sequence[int] | None = None, **overrides) -> list[RunSpec]:
    """Stage 1: the lambda study's runs, seed by seed (by default the profile's
    :data:`LAMBDA_SEEDS`; seed 0 first, the paper study's own lambda runs)."""
    specs = []
    for seed in LAMBDA_SEEDS[profile] if seeds is None else seeds:
        specs += [RunSpec(f"{spec.name} seed{seed}", spec.config, spec.group)
                  for spec in lambda_specs(profile, lambdas, seed=seed, **overrides)]
    return specs


def agent_runs(profile: str, robots: Sequence[str] = ROBOTS, algos: Sequence[str] = AGENTS,
               seeds: Sequence[int] | None = None, lambda_star: float | None = None,
               **overrides) -> list[RunSpec]:
    """Stages 2-4: the agents' runs on the paper's sequence (the profile's seeds by default),
    stage by stage and, within a stage, robot by robot. The EWC agents take frozen anchors at
    ``lambda_star``; while it is None they are left out (they cannot run before stage 1 has
    chosen it)."""
    for algo in algos:
        if algo not in AGENTS:
            raise ValueError(f"unknown agent {algo!r} of the {NAME} study; choose from {AGENTS}")
    def stage(algo: str, robot: str) -> list[RunSpec]:
        needs_lambda = dict(AGENT_STAGES)[algo]
        extra = {"ewc_anchor": "frozen", "ewc_lambda": float(lambda_star)} if needs_lambda else {}
        made = study_specs(profile, (robot,), (algo,), seeds, **{**extra, **overrides})
        if algo in FORKS.values():  # a fork source: keep the checkpoint before the first consolidation
            made = [replace(s, config=s.config.replace(keep_checkpoint=s.config.epochs_per_task - 1))
                    for s in made]
        if algo in FORKS:
            sources = {s.config.seed: s for s in stage(FORKS[algo], robot)}
            made = [replace(s, fork_from=sources[s.config.seed]) for s in made]
        return made

    specs = []
    for algo, needs_lambda in AGENT_STAGES:
        if algo not in algos or (needs_lambda and lambda_star is None):
            continue
        for robot in robots:
            specs += stage(algo, robot)
    return specs


def waiting_for_lambda(algos: Sequence[str] = AGENTS, lambda_star: float | None = None) -> tuple[str, ...]:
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
    """Per lambda: the mean and population std over seeds (``<column>_std``) of the final nominal
    and back returns and of the score, with the seeds counted.

    ``finals``: one row per run with columns ``lambda``, ``seed``, ``nominal``, ``back`` (the
    final returns).
    """
    frame = finals.assign(score=(finals["nominal"] + finals["back"]) / 2)
    grouped = frame.groupby("lambda")
    table = grouped[["nominal", "back", "score"]].mean()
    for column in ("nominal", "back", "score"):
        table[f"{column}_std"] = grouped[column].std(ddof=0)
    table["seeds"] = grouped["seed"].nunique()
    return table.sort_index()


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
    pairs = wide[[best, second]].dropna()  # the seeds both lambdas ran
    paired = (pairs[best] - pairs[second]).to_numpy()
    # An interval from one seed on (degenerate with one): the tests hold the two-seed one.
    interval = S.paired_interval(pairs[best], pairs[second], min_seeds=1)
    return {"lambda_star": best, "runner_up": second,
            "margin": float(paired.mean()) if len(paired) else float("nan"),
            "margin_ci": interval, "at_edge": best in (scores.index.min(), scores.index.max()),
            "scores": scores}



def decide_lambda(specs: Sequence[RunSpec], results) -> tuple[float, dict] | None:
    """The study's rule on the finished lambda runs of ``specs``: ``(lambda*, details)``, the
    details being :func:`choose_lambda`'s (its score table, the margin to the runner-up) and
    the rule's inputs (``finals``: :func:`final_returns`); None while fewer than two lambdas
    have a complete run."""
    finals = final_returns([M.load_run(s.folder(results), name=s.name) for s in specs])
    if finals["lambda"].nunique() < 2:
        return None
    chosen = choose_lambda(finals)
    details = {key: chosen[key] for key in ("runner_up", "margin", "margin_ci", "at_edge", "scores")}
    return chosen["lambda_star"], {**details, "finals": finals}


def final_returns(runs: Sequence[M.Run]) -> pd.DataFrame:
    """The final returns of the lambda runs that reached the end of the back visit, one row per
    run as :func:`choose_lambda` reads them (:func:`safecl.metrics.lambda_final_returns` over the
    last :data:`FINAL_EPOCHS` epochs); shorter runs are left out."""
    rows = []
    for run in runs:
        lam = float(run.config["ewc_lambda"])
        final = M.lambda_final_returns({lam: run}, epochs_per_task=run.epochs_per_task,
                                       last=FINAL_EPOCHS).iloc[0]
        if final["complete"]:
            rows.append({"lambda": lam, "seed": int(run.config["seed"]),
                         "nominal": float(final["nominal"]), "back": float(final["second"])})
    return pd.DataFrame(rows, columns=["lambda", "seed", "nominal", "back"])


def seed_mean_runs(runs: Sequence[M.Run]) -> dict[float, M.Run]:
    """``{lambda: Run}`` whose log is the epoch-by-epoch mean over the seeds of that lambda's runs
    (as far as the shortest of them goes): the lambda study's curves drawn as means over seeds."""
    by_lambda: dict[float, list[M.Run]] = {}
    for run in runs:
        by_lambda.setdefault(float(run.config["ewc_lambda"]), []).append(run)
    means = {}
    for lam, group in by_lambda.items():
        length = min(len(run.progress) for run in group)
        frames = [run.progress.select_dtypes("number").iloc[:length].reset_index(drop=True)
                  for run in group]
        mean = sum(frames[1:], frames[0]) / len(frames)
        means[lam] = M.Run(progress=mean, config=group[0].config,
                           name=f"lambda {lam:g}, mean of {len(group)} seed(s)")
    return means


# ---------------------------------------------------------------------------------------------
# The chapter: the agents side by side, the paper's findings judged again, three new questions.
# ---------------------------------------------------------------------------------------------

ROWS: tuple[tuple[str, str, bool], ...] = (
    ("CPO", "cpo", False),
    (f"PPO+EWC, {AUTHORS_EWC}", "ppo-ewc", False),
    (f"Safe EWC, {AUTHORS_EWC}", "safe-ewc", False),
    (f"PPO+EWC, {WORKING_EWC}", "ppo-ewc", True),
    (f"Safe EWC, {WORKING_EWC}", "safe-ewc", True),
    ("PPO", "ppo", True),
    ("PPO-Lag", "ppo-lag", True),
    (f"PPO-Lag+EWC, {WORKING_EWC}", "ppo-lag-ewc", True),
)
"""The chapter's rows: (label, algorithm, from this study) in table order. The rows not from this
study are the paper study's runs (CPO, and the EWC agents with the authors' live anchors)."""
ROWS_LABELS: tuple[str, ...] = tuple(label for label, _, _ in ROWS)
ROW_COLOURS: dict[str, str] = {label: ALGORITHMS[algo].colour for label, algo, _ in ROWS}
"""Each row's colour in the chapter's figures: its algorithm's, the same for both EWC variants
of an agent, which their line styles tell apart (:func:`safecl.reporting.palette.agent_style`:
the authors' EWC dashed)."""
NEW_ROWS: tuple[str, ...] = tuple(label for label, _, new in ROWS if new)
"""The rows this study trains."""


def row_specs(profile: str, robot: str, lambda_star: float | None = None,
              seeds: Sequence[int] | None = None) -> dict[str, list[RunSpec]]:
    """``{row label: specs}`` of one robot (rows waiting for lambda* have no specs)."""
    from safecl.grid.specs import DEFAULT_SEEDS

    seeds = DEFAULT_SEEDS[profile] if seeds is None else seeds
    ours = agent_runs(profile, (robot,), AGENTS, seeds, lambda_star)
    out = {}
    for label, algo, new in ROWS:
        if new:
            out[label] = [s for s in ours if s.config.algo == algo]
        else:
            out[label] = study_specs(profile, (robot,), (algo,), seeds)
    return out


def as_paper_agents(rows: dict, ewc: str = WORKING_EWC) -> dict:
    """The rows as the paper's three agents (``cpo``, ``ppo-ewc``, ``safe-ewc``) with the EWC of
    ``ewc``: what :mod:`safecl.analysis.findings` judges."""
    picked = {"cpo": rows.get("CPO"), "ppo-ewc": rows.get(f"PPO+EWC, {ewc}"),
              "safe-ewc": rows.get(f"Safe EWC, {ewc}")}
    return {agent: runs for agent, runs in picked.items() if runs}
