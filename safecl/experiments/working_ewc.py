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

Every run lives where the grid keeps a run of its config, beside the paper study's runs and
never in their folders: stage 1 in ``results/<profile>/lambda`` (its seed-0 runs are the paper
study's lambda runs), stages 2-4 in ``results/<profile>/study/<robot>/<algo>/seed<k>-<hash>``,
where the config hash tells a frozen-anchor run from the paper study's live one. CPO and the
live-anchor agents are the paper study's own runs.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence

import numpy as np
import pandas as pd

from safecl import columns as C
from safecl import metrics as M
from safecl.algorithms import ALGORITHMS, ewc_twin, uses_ewc
from safecl.experiments.grid import RunSpec, lambda_specs, study_specs
from safecl.reporting.permutation import max_t_test
from safecl.study import PAPER_LAMBDAS, ROBOTS

NAME = "working-ewc"
"""The study's name (``safecl grid --study working-ewc``)."""

LAMBDAS: tuple[float, ...] = PAPER_LAMBDAS
"""The lambda grid: the paper's, extended past an end when the choice falls on it."""

LAMBDA_SEEDS: dict[str, tuple[int, ...]] = {"smoke": (0,), "quick": (0,), "paper": (0, 1, 2)}
"""Seeds of the lambda study per profile: at paper scale three (the paper ran seed 0 only); the
small profiles keep their one seed, so their books train nothing new."""

LAMBDA_STAR: float | None = 5.0
"""lambda*, the rule's choice from the committed lambda runs (None until they are all finished;
``tests/experiments/test_working_ewc.py`` holds it equal to what :func:`choose_lambda` picks).
Recorded from the 18 runs of seeds 0-2: the Working EWC chapter shows the scores and how close
the runner-up is."""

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
take their first epochs from it (:mod:`safecl.experiments.fork`, held equal to runs from scratch
by ``tests/experiments/test_fork.py``)."""


def lambda_runs(profile: str, lambdas: Sequence[float] = LAMBDAS,
                seeds: Sequence[int] | None = None, **overrides) -> list[RunSpec]:
    """Stage 1: the lambda study's runs, seed by seed (by default the profile's
    :data:`LAMBDA_SEEDS`; seed 0 first, the paper study's own lambda runs)."""
    specs = []
    for seed in LAMBDA_SEEDS[profile] if seeds is None else seeds:
        specs += [RunSpec(f"{spec.name} seed{seed}", spec.config, spec.group)
                  for spec in lambda_specs(profile, lambdas, seed=seed, **overrides)]
    return specs


def recorded_lambda_star(profile: str) -> float | None:
    """lambda* as recorded for ``profile``: :data:`LAMBDA_STAR` at paper scale; None for the small
    profiles, whose chapter applies the rule to their own lambda runs."""
    return LAMBDA_STAR if profile == "paper" else None


def agent_runs(profile: str, robots: Sequence[str] = ROBOTS, algos: Sequence[str] = AGENTS,
               seeds: Sequence[int] | None = None, lambda_star: float | None | type(...) = ...,
               **overrides) -> list[RunSpec]:
    """Stages 2-4: the agents' runs on the paper's sequence (the profile's seeds by default),
    stage by stage and, within a stage, robot by robot. The EWC agents take frozen anchors at
    ``lambda_star``; while it is None they are left out (they cannot run before stage 1 has
    chosen it). ``lambda_star`` defaults to :func:`recorded_lambda_star`."""
    if lambda_star is ...:
        lambda_star = recorded_lambda_star(profile)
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


def waiting_for_lambda(algos: Sequence[str] = AGENTS, lambda_star: float | None | type(...) = ...,
                       profile: str = "paper") -> tuple[str, ...]:
    """The agents of ``algos`` that wait for lambda* (none once it is chosen)."""
    if lambda_star is ...:
        lambda_star = recorded_lambda_star(profile)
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

AUTHORS_EWC, WORKING_EWC = "authors' EWC", "working EWC"


def _greyed(colour: str, weight: float = 0.55) -> str:
    """``colour`` (``#rrggbb``) mixed with mid grey, ``weight`` of the grey."""
    channels = (int(colour[i:i + 2], 16) for i in (1, 3, 5))
    return "#" + "".join(f"{round((1 - weight) * c + weight * 0x80):02x}" for c in channels)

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
ROW_COLOURS: dict[str, str] = {
    label: ALGORITHMS[algo].colour if not label.endswith(AUTHORS_EWC) else _greyed(ALGORITHMS[algo].colour)
    for label, algo, _ in ROWS}
"""Each row's colour in the chapter's figures: its algorithm's, greyed for the authors' EWC so
that one algorithm's two EWC rows can be told apart."""
NEW_ROWS: tuple[str, ...] = tuple(label for label, _, new in ROWS if new)
"""The rows this study trains."""


def row_specs(profile: str, robot: str, lambda_star: float | None | type(...) = ...,
              seeds: Sequence[int] | None = None) -> dict[str, list[RunSpec]]:
    """``{row label: specs}`` of one robot (rows waiting for lambda* have no specs)."""
    from safecl.experiments.grid import DEFAULT_SEEDS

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
    ``ewc``: what :mod:`safecl.experiments.findings` judges."""
    picked = {"cpo": rows.get("CPO"), "ppo-ewc": rows.get(f"PPO+EWC, {ewc}"),
              "safe-ewc": rows.get(f"Safe EWC, {ewc}")}
    return {agent: runs for agent, runs in picked.items() if runs}


def questions():
    """The three questions the paper could not answer, as claims on the chapter's rows
    (:class:`safecl.experiments.findings.Claim`; a claim holds when its statistic is below 0)."""
    from safecl.experiments.findings import less

    ppo_ewc, safe, live_safe = f"PPO+EWC, {WORKING_EWC}", f"Safe EWC, {WORKING_EWC}", f"Safe EWC, {AUTHORS_EWC}"
    return (
        ("Does a working EWC forget less than PPO?", less("forget_pct", ppo_ewc, "PPO")),
        ("Does it forget less than PPO in return units?", less("forget", ppo_ewc, "PPO")),
        ("Does it cost final reward against PPO?", less("final_reward", ppo_ewc, "PPO")),
        ("Is Safe EWC with the authors' EWC (PPO on r - beta c) safer than PPO?",
         less("total_cost", live_safe, "PPO")),
        ("Does the working EWC make Safe EWC safer than the reward shaping alone?",
         less("total_cost", safe, live_safe)),
    )


def judge_questions(values) -> pd.DataFrame:
    """Each question's claim judged on ``values`` (:func:`safecl.experiments.findings.seed_values`
    of the rows), one row per question."""
    from safecl.experiments.findings import interval_text, judge

    rows = []
    for question, claim in questions():
        verdict = judge(claim, values)
        rows.append({"question": question, "claim": claim.text(), "statistic": verdict["statistic"],
                     "95% CI": interval_text(verdict),
                     "verdict": verdict["verdict"]})
    return pd.DataFrame(rows)


COMPARED_METRICS: tuple[str, ...] = (*M.PAPER_METRICS, "forget")
"""What the chapter compares agents on: the paper's three metrics, and the forgetting in return
units, which stays readable where Forget % does not (a task left near zero return)."""


def cell_differences(a: Sequence[M.Run], b: Sequence[M.Run], convention: str = "paper",
                     reps: int = 10_000, seed: int = 0,
                     metrics: Sequence[str] = COMPARED_METRICS) -> pd.DataFrame:
    """Per (metric, task): mean of ``a`` minus mean of ``b`` over their seeds, with a 95%
    percentile bootstrap interval (each side's seeds resampled independently); ``same`` when the
    interval holds 0, i.e. the two agents cannot be told apart on that cell
    (:func:`mean_difference`). Column ``p (max-T)`` is each cell's p-value adjusted for the whole
    table (:func:`safecl.reporting.permutation.max_t_test` over the runs' cells), so that the
    table can be read as one test of "the two agents are the same"; ``attrs["permutation"]``
    holds the test's result."""
    from safecl.study import TASKS

    per_a = [M.task_metrics(run, convention=convention) for run in a]
    per_b = [M.task_metrics(run, convention=convention) for run in b]
    rng = np.random.default_rng(seed)
    rows, cells = [], []
    for metric in metrics:
        name = M.METRIC_LABELS[metric]
        for task in TASKS:
            x = np.array([m[task][metric] for m in per_a if task in m], dtype=float)
            y = np.array([m[task][metric] for m in per_b if task in m], dtype=float)
            x, y = x[np.isfinite(x)], y[np.isfinite(y)]
            if not len(x) or not len(y):
                continue
            difference, low, high, same = mean_difference(x, y, rng, reps)
            rows.append({"metric": name, "task": task, "difference": difference,
                         "ci_low": low, "ci_high": high, "same": same, "seeds": f"{len(x)}/{len(y)}"})
            cells.append((metric, task))
    table = pd.DataFrame(rows)
    if cells:
        def matrix(per_run):
            return np.array([[m.get(task, {}).get(metric, np.nan) for metric, task in cells] for m in per_run])
        tested = max_t_test(matrix(per_a), matrix(per_b), seed=seed)
        table["p (max-T)"] = tested.adjusted
        table.attrs["permutation"] = tested
    return table


def mean_difference(x: np.ndarray, y: np.ndarray, rng: np.random.Generator,
                    reps: int = 10_000) -> tuple[float, float, float, bool]:
    """``mean(x) - mean(y)``, its 95% percentile bootstrap interval (each side resampled on its
    own) and whether the interval holds 0 (the two cannot be told apart). With fewer than two
    values on a side there is no interval (NaN), and nothing can be told apart."""
    difference = float(np.mean(x) - np.mean(y))
    if len(x) < 2 or len(y) < 2:
        return difference, float("nan"), float("nan"), True
    boot = (x[rng.integers(0, len(x), (reps, len(x)))].mean(axis=1)
            - y[rng.integers(0, len(y), (reps, len(y)))].mean(axis=1))
    low, high = np.percentile(boot, [2.5, 97.5])
    return difference, float(low), float(high), bool(low <= 0 <= high)


def first_epochs_agree(a: Sequence[M.Run], b: Sequence[M.Run]) -> tuple[int, int]:
    """Of the seeds both ``a`` and ``b`` ran, in how many the two runs log the same return in
    their first epoch: (agreeing, shared seeds). That epoch's episodes are collected before any
    update, from the same weights and environment seeds, so a difference there is float rounding
    in the simulation and the acting (which is not the same on every CPU), not the algorithm.
    Seeds whose first epoch finished no episode (a NaN return) are left out."""
    first = {}
    for runs, side in ((a, 0), (b, 1)):
        for run in runs:
            if len(run.progress):
                first.setdefault(run.config.get("seed"), [None, None])[side] = float(run.progress[C.RETURN].iloc[0])
    shared = [pair for pair in first.values() if None not in pair and np.isfinite(pair).all()]
    return sum(x == y for x, y in shared), len(shared)


def differences_in_words(cells: pd.DataFrame) -> str:
    """:func:`cell_differences` as one clause per metric: the tasks on which the first agent is
    higher, and lower, than the second (the cells whose interval excludes 0), each with the
    difference of the means; the cells that cannot be told apart are not named."""
    clauses = []
    for metric, group in cells.groupby("metric", sort=False):
        told = group[~group["same"]]
        sides = []
        for word, side in (("higher", told[told["difference"] > 0]), ("lower", told[told["difference"] < 0])):
            if len(side):
                sides.append(f"{word} on " + ", ".join(f"{r.task} ({r.difference:+.0f})" for r in side.itertuples()))
        clauses.append(f"{metric} " + (" and ".join(sides) if sides else "not told apart on any task"))
    return "; ".join(clauses)


def control_in_words(cells: pd.DataFrame) -> str:
    """:func:`cell_differences` of the authors' PPO+EWC against PPO (the control, predicted the
    same) in words: the seeds, how many cells cannot be told apart, and the others."""
    live, ppo = cells["seeds"].iloc[0].split("/")
    words = (f"{live} seeds of the authors' PPO+EWC, {ppo} of PPO; {int(cells['same'].sum())} of "
             f"{len(cells)} cells cannot be told apart; the authors' PPO+EWC minus PPO where the 95% "
             f"interval excludes 0: {differences_in_words(cells)}")
    tested = cells.attrs.get("permutation")
    return words if tested is None else f"{words}; {family_in_words(tested, cells)}"


def family_in_words(tested, cells: pd.DataFrame) -> str:
    """The max-T permutation test of a :func:`cell_differences` table in words: a 95% interval
    excludes 0 by chance in about one cell in twenty, so the table is read as one test."""
    if not np.isfinite(tested.p_value):
        return "no cell has a value in every run, so the table cannot be tested as a whole"
    used = int(np.isfinite(cells["p (max-T)"]).sum())
    splits = f"all {tested.splits}" if tested.exact else f"{tested.splits - 1} random"
    told = int((cells["p (max-T)"] < 0.05).sum())
    verdict = ("the runs are consistent with one agent" if tested.p_value >= 0.05 else
               f"they differ, on {told} cell{'s' * (told != 1)} after the adjustment")
    return (f"as one test of the whole table (by chance a 95% interval excludes 0 in about one cell "
            f"in twenty), the largest standardised difference over its {used} cells, against {splits} "
            f"splits of the runs in two, gives p = {tested.p_value:.2f}: {verdict}")


def seed_counts(cells: pd.DataFrame) -> str:
    """The seeds behind :func:`cell_differences` of working against authors' EWC, in words."""
    working, authors = cells["seeds"].iloc[0].split("/")
    return f"{working} seed{'s' * (working != '1')} with the working EWC, {authors} with the authors'"


def plasticity_in_words(table: pd.DataFrame, agent: str, max_passes: int) -> str | None:
    """The :func:`safecl.metrics.plasticity_table` rows of ``agent`` with the working EWC and with
    the authors' in one sentence: the policy std at the first anchor and at the end, the update KL
    and PPO's passes after the first task; None unless both rows are there."""
    by = table.set_index("agent")
    working, authors = f"{agent}, {WORKING_EWC}", f"{agent}, {AUTHORS_EWC}"
    if working not in by.index or authors not in by.index:
        return None
    w, a = by.loc[working], by.loc[authors]
    return (f"with the working EWC, {agent}'s policy std is {w.std_first_anchor:.2f} when the first anchor "
            f"is set and {w.std_end:.2f} at the end (with the authors' EWC {a.std_first_anchor:.2f} and "
            f"{a.std_end:.2f}); after its first task an update moves the policy by a mean KL of "
            f"{w.kl_after:.4f} (authors' {a.kl_after:.4f}), and PPO makes {w.passes_after:.1f} of its "
            f"at most {max_passes} passes an epoch (authors' {a.passes_after:.1f}): the KL early stop "
            f"{'seldom' if w.passes_after > 0.9 * max_passes else 'still'} ends them")


def reach_in_words(table: pd.DataFrame, agent: str, lambdas: Sequence[float], lambda_star: float,
                   tasks: int) -> str | None:
    """What the penalty forbids the log-std (:func:`safecl.metrics.log_std_reach`), in one sentence:
    the move of the log-std of ``agent`` with the authors' EWC after its first task (the log of its
    mean std's ratio, a :func:`safecl.metrics.plasticity_table` row), the largest lambda that still
    allows it with one anchor, and the reach at lambda* with one anchor and with ``tasks``; None
    without the authors' row or where its std did not shrink."""
    by = table.set_index("agent")
    authors = f"{agent}, {AUTHORS_EWC}"
    if authors not in by.index:
        return None
    move = float(M.log_std_move(by.loc[[authors]]).iloc[0])
    if not move > 0:
        return None
    largest = M.strength_for_reach(move)
    allowed = [lam for lam in lambdas if lam <= largest]
    where = ("no lambda of the grid allows it" if not allowed else
             f"of the grid, only lambda = {', '.join(f'{lam:g}' for lam in allowed)} allow{'s' if len(allowed) == 1 else ''} it")
    return (f"the authors' {agent} moves its log-std by {move:.2f} after its first task (the log of its "
            f"mean std's ratio); a working penalty forbids that move at any lambda above "
            f"{largest:.2f} ({where}): at lambda* = {lambda_star:g} the log-std cannot settle further than "
            f"{M.log_std_reach(lambda_star):.3f} from one anchor, {M.log_std_reach(lambda_star, tasks):.3f} "
            f"once each of the {tasks} tasks has one")
