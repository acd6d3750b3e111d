"""The EWC frontier: how much an EWC that trains remembers against how much it still learns.

The working-EWC study measured one EWC (every actor parameter penalised, the observation
normaliser running over every task, lambda 0.5-100) and found an actor that barely moves. This
study maps the whole trade-off on the lambda study's protocol (HalfCheetah, nominal then back,
1M steps each, evaluated deterministically on both tasks every epoch; PPO+EWC with frozen
anchors; seeds :data:`SEEDS`), one run per point of three arms (:data:`ARMS`):

- **today's EWC**: lambda from 0 (PPO: the penalty is zero, so the agent is PPO bit for bit)
  through 0.001-0.3, beside the committed 0.5-100 (those runs are the lambda study's, reused);
- **the normaliser anchored** (``obs_normalizer = "frozen-after-first-visit"``), every actor
  parameter penalised, lambda 0 and 0.001-100;
- **the normaliser anchored, the log-std free** (``ewc_params = "mean"``), lambda 0.001-1000
  (its lambda 0 is the previous arm's: without a penalty the coverage changes nothing).

Each grid spans decades so that one end behaves like PPO and the other like a frozen actor.

Every run of a seed shares its first 49 epochs: no field a point changes acts before the first
visit ends (:data:`~safecl.identity.INERT_IN_FIRST_VISIT`, and lambda), so today's lambda-0 run
keeps its checkpoint of epoch 49 (``keep_checkpoint``) and every other new point of that seed is
forked from it (:mod:`safecl.grid.fork`) and trains its last 51 epochs.

The choice rule, :func:`choose_point`, was committed before any of these runs started.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from safecl import metrics as M
from safecl import stats as S
from safecl.config import TrainConfig, profile_config
from safecl.grid.specs import RunSpec, lambda_specs
from safecl.studies.working_ewc import FINAL_EPOCHS
from safecl.study import PAPER_LAMBDAS

NAME = "ewc-frontier"
"""The study's name (``safecl grid --study ewc-frontier``)."""

SEEDS: Mapping[str, tuple[int, ...]] = {"smoke": (0,), "quick": (0,), "paper": (0, 1, 2)}
"""Seeds of every point, per profile (the lambda study's three at paper scale)."""


@dataclass(frozen=True)
class Arm:
    """One EWC variant of the frontier: its settings and its lambda grid."""

    name: str
    label: str
    settings: Mapping[str, Any]
    """Config fields the arm sets beside the lambda study's (``obs_normalizer``, ``ewc_params``)."""
    lambdas: tuple[float, ...]
    """Its points, the new ones and, for today's EWC, the lambda study's committed ones."""
    zero_from: str | None = None
    """The arm whose lambda-0 run is this arm's lambda 0 (the same computation), if not its own."""


_DEFAULTS = {name: getattr(TrainConfig(), name) for name in ("obs_normalizer", "ewc_params")}
"""The settings an arm may change, at the values of today's EWC (the config's defaults)."""
FROZEN = {"obs_normalizer": "frozen-after-first-visit"}
NEW_TODAY: tuple[float, ...] = (0.0, 0.001, 0.003, 0.01, 0.03, 0.1, 0.3)
"""Today's EWC below the lambda study's grid: lambda 0 and 0.001-0.3."""

ARMS: tuple[Arm, ...] = (
    Arm("today", "today's EWC", {}, NEW_TODAY + tuple(PAPER_LAMBDAS)),
    Arm("normaliser-anchored", "normaliser anchored", dict(FROZEN),
        (0.0, 0.001, 0.01, 0.1, 1.0, 10.0, 100.0)),
    Arm("normaliser-anchored-std-free", "normaliser anchored, log-std free",
        {**FROZEN, "ewc_params": "mean"}, (0.0, 0.001, 0.01, 0.1, 1.0, 10.0, 100.0, 1000.0),
        zero_from="normaliser-anchored"),
)
"""The frontier's arms, in the order the chapter shows them."""

ARM_NAMES: tuple[str, ...] = tuple(arm.name for arm in ARMS)
CONTROL = ("today", 0.0)
"""The point every other is measured against: PPO as the studies train it (lambda 0, today's
normaliser)."""
SOURCE = CONTROL
"""The point whose kept checkpoint every new point of its seed is forked from."""


REFERENCES: tuple[str, ...] = ("cpo",)
"""Agents drawn beside the arms as reference points, trained on the same two tasks with the same
seeds: CPO, the paper's safe agent. The authors' PPO+EWC needs no run of its own: its penalty has
no gradient, so on these tasks it trains the control's agent, PPO
(:mod:`safecl.analysis.inert_ewc`)."""


def reference_runs(profile: str, seeds: Sequence[int] | None = None, **overrides) -> list[RunSpec]:
    """The runs of the reference points (the study's ``references`` stage): each agent of
    :data:`REFERENCES` on the lambda study's protocol (HalfCheetah, nominal then back, evaluated
    every epoch), seed by seed."""
    seeds = SEEDS[profile] if seeds is None else tuple(seeds)
    return [RunSpec(f"frontier/reference/{algo} seed{seed}",
                    profile_config(profile, robot="halfcheetah", algo=algo, seed=seed,
                                   tasks=("nominal", "back"), eval_every=1, **overrides),
                    group="lambda")
            for seed in seeds for algo in REFERENCES]


SMALL_LAMBDAS: tuple[float, ...] = (0.0, 0.01, 100.0)
"""The points the small profiles (smoke, quick) run of each arm, beside today's lambda-study
points, which their lambda chapter trains anyway: the chapter's code runs on every arm at both
ends and in between, in seconds."""


def arm_lambdas(arm: Arm, profile: str) -> tuple[float, ...]:
    """The lambdas of ``arm`` that ``profile`` runs (all at paper scale)."""
    if profile == "paper":
        return arm.lambdas
    return tuple(lam for lam in arm.lambdas
                 if lam in SMALL_LAMBDAS or (arm.name == "today" and lam in PAPER_LAMBDAS))


def get_arm(name: str) -> Arm:
    for arm in ARMS:
        if arm.name == name:
            return arm
    raise ValueError(f"unknown arm {name!r} of the {NAME} study; choose from {ARM_NAMES}")


def point_spec(profile: str, arm: Arm, lam: float, seed: int, **overrides) -> RunSpec:
    """The run of one point: the lambda study's run at ``lam`` with the arm's settings (an arm
    whose lambda 0 is another's takes that arm's run)."""
    if lam == 0.0 and arm.zero_from is not None:
        arm = get_arm(arm.zero_from)
    (spec,) = lambda_specs(profile, (lam,), seed=seed, **{**arm.settings, **overrides})
    return replace(spec, name=f"frontier/{arm.name}/lambda{lam:g} seed{seed}")


def frontier_runs(profile: str, seeds: Sequence[int] | None = None, **overrides) -> list[RunSpec]:
    """Every run of the study, each once, in the order the grid trains them: the forks' sources
    (lambda 0, today's normaliser) seed by seed, then the other new points seed by seed, arm by
    arm; the committed lambda-study points come last (the grid finds them finished)."""
    seeds = SEEDS[profile] if seeds is None else tuple(seeds)
    sources = {}
    for seed in seeds:
        spec = point_spec(profile, get_arm(SOURCE[0]), SOURCE[1], seed, **overrides)
        keep = spec.config.epochs_per_task - 1  # the epoch before the first consolidation
        sources[seed] = replace(spec, config=spec.config.replace(keep_checkpoint=keep))
    specs, seen = list(sources.values()), {s.hash for s in sources.values()}
    committed = []
    for seed in seeds:
        for arm in ARMS:
            for lam in arm_lambdas(arm, profile):
                spec = point_spec(profile, arm, lam, seed, **overrides)
                if spec.hash in seen:
                    continue
                seen.add(spec.hash)
                if arm.name == "today" and lam in PAPER_LAMBDAS:
                    committed.append(spec)
                else:
                    specs.append(replace(spec, fork_from=sources[seed]))
    return specs + committed


def control_specs(specs: Sequence[RunSpec]) -> list[RunSpec]:
    """The runs of :data:`CONTROL` among ``specs`` (points of the study), one per seed."""
    return [spec for spec in specs if point_of(spec.config.to_dict()) == CONTROL]


def point_of(config: Mapping[str, Any]) -> tuple[str, float]:
    """(arm, lambda) of a run's config (a ``config.json`` dict); lambda 0 names the first arm
    whose settings it has."""
    if config.get("algo") != "ppo-ewc":
        raise ValueError(f"a {config.get('algo')} run is no point of the {NAME} study (its points are PPO+EWC)")
    lam = float(config["ewc_lambda"])
    settings = {k: config.get(k) or default for k, default in _DEFAULTS.items()}  # old configs lack them
    for arm in ARMS:
        if settings == {**_DEFAULTS, **arm.settings}:
            return arm.name, lam
    raise ValueError(f"config {dict(config)} is no point of the {NAME} study")


# ---------------------------------------------------------------------------------------------
# The choice rule, committed before any frontier run started.
#
# Per run: retention = its final nominal return (what it remembers of the first task), plasticity
# = its final back return (what it learnt of the second), each the mean deterministic evaluation
# return over the last FINAL_EPOCHS epochs of the back visit (the lambda study's finals). Per
# point: the means over its seeds. A point is eligible when its plasticity is at least
# PLASTICITY_SHARE of the control's (lambda 0, today's normaliser: PPO as the studies train it;
# the control minus 10% of its size, should its plasticity be negative, as at smoke scale),
# so a frozen actor, which learns nothing of the second task, can never be chosen. The choice is
# the eligible point of highest retention; the control itself is eligible, so "no EWC" is a legal
# answer. How clear it is: the paired retention difference between the choice and the runner-up
# among the eligible, and between the choice and the control, seed by seed, each with a
# percentile bootstrap interval over seeds (safecl.stats.paired_interval: from 3 seeds on).
# ---------------------------------------------------------------------------------------------

PLASTICITY_SHARE = 0.9
"""The least plasticity an eligible point keeps, as a share of the control's."""


def point_table(finals: pd.DataFrame) -> pd.DataFrame:
    """Per (arm, lambda): mean and population std over seeds of retention and plasticity, and the
    seeds counted. ``finals``: one row per run with ``arm``, ``lambda``, ``seed``, ``retention``,
    ``plasticity``."""
    grouped = finals.groupby(["arm", "lambda"])
    table = grouped[["retention", "plasticity"]].mean()
    for column in ("retention", "plasticity"):
        table[f"{column}_std"] = grouped[column].std(ddof=0)
    table["seeds"] = grouped["seed"].nunique()
    return table


def _pairs(finals: pd.DataFrame, a: tuple[str, float],
           b: tuple[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """The retentions of points ``a`` and ``b`` over the seeds both ran, seed by seed."""
    wide = finals.pivot_table(index="seed", columns=["arm", "lambda"], values="retention")
    both = pd.concat({"a": wide[a], "b": wide[b]}, axis=1).dropna()
    return both["a"].to_numpy(), both["b"].to_numpy()


def _paired(finals: pd.DataFrame, a: tuple[str, float],
            b: tuple[str, float]) -> tuple[float, tuple[float, float]]:
    """The mean paired retention difference ``a - b`` and its 95% bootstrap interval over seeds
    (:func:`safecl.stats.paired_interval`; none for fewer than :data:`safecl.stats.MIN_SEEDS`
    shared seeds)."""
    x, y = _pairs(finals, a, b)
    return (float((x - y).mean()) if len(x) else float("nan")), S.paired_interval(x, y)


def choose_point(finals: pd.DataFrame) -> dict:
    """Apply the rule to ``finals`` (as for :func:`point_table`; it must hold the control).

    Returns ``choice`` and ``runner_up`` ((arm, lambda); the runner-up None when one point is
    eligible), ``bar`` (the plasticity an eligible point needs), ``eligible`` (the points, best
    first), ``margin`` and ``margin_ci`` (retention of the choice minus the runner-up's, paired by
    seed, with its 95% bootstrap interval, none for fewer than :data:`safecl.stats.MIN_SEEDS`
    seeds), ``over_control`` and ``over_control_ci`` (the same against the control) and
    ``table`` (:func:`point_table` with an ``eligible`` column).
    """
    table = point_table(finals)
    if CONTROL not in table.index:
        raise ValueError(f"the rule needs the control point {CONTROL} (lambda 0, today's EWC)")
    control = float(table.loc[CONTROL, "plasticity"])
    bar = control - (1 - PLASTICITY_SHARE) * abs(control)  # 0.9 x control when it is positive
    table["eligible"] = table["plasticity"] >= bar
    ranked = table[table["eligible"]].sort_values("retention", ascending=False, kind="stable")
    points = [tuple(index) for index in ranked.index]
    choice = points[0]
    runner_up = points[1] if len(points) > 1 else None
    margin, margin_ci = (_paired(finals, choice, runner_up) if runner_up
                         else (float("nan"), S.NAN_INTERVAL))
    over, over_ci = _paired(finals, choice, CONTROL)
    return {"choice": choice, "runner_up": runner_up, "bar": bar, "eligible": points,
            "margin": margin, "margin_ci": margin_ci,
            "over_control": over, "over_control_ci": over_ci, "table": table}


def final_row(spec: RunSpec, results: str | Path) -> dict | None:
    """A finished run's point, seed, retention and plasticity (what the rule reads); None
    unless it is finished."""
    finals = _finals(spec, results)
    if finals is None:
        return None
    arm, lam = point_of(spec.config.to_dict())
    return {"arm": arm, "lambda": lam, "seed": spec.config.seed, **finals}


def reference_row(spec: RunSpec, results: str | Path) -> dict | None:
    """A finished reference run's agent, seed, retention and plasticity, read as the rule reads
    a point's; None unless it is finished."""
    finals = _finals(spec, results)
    return None if finals is None else {"agent": spec.config.algo, "seed": spec.config.seed, **finals}


def _finals(spec: RunSpec, results: str | Path) -> dict | None:
    from safecl.runfolder import run_status

    folder = spec.folder(results)
    if not folder.is_dir() or run_status(folder)["state"] != "finished":
        return None
    run = M.load_run(folder, name=spec.name)
    final = M.lambda_final_returns({spec.config.ewc_lambda: run}, epochs_per_task=run.epochs_per_task,
                                   last=FINAL_EPOCHS).iloc[0]
    return {"retention": float(final["nominal"]), "plasticity": float(final["second"])}


DECISION_KEYS = ("runner_up", "bar", "eligible", "margin", "margin_ci", "over_control",
                 "over_control_ci", "table")


def decide_point(specs: Sequence[RunSpec], results: str | Path) -> tuple[list, dict] | None:
    """The study's rule on the finished runs of ``specs``: ``([arm, lambda], details)``, the
    details :func:`choose_point`'s with its inputs (``finals``: :func:`final_row` per run); None
    until the control has a finished run."""
    rows = [row for spec in specs if (row := final_row(spec, results)) is not None]
    finals = pd.DataFrame(rows, columns=["arm", "lambda", "seed", "retention", "plasticity"])
    control = (finals["arm"] == CONTROL[0]) & (finals["lambda"] == CONTROL[1])
    if not control.any():
        return None
    picked = choose_point(finals)
    return list(picked["choice"]), {**{k: picked[k] for k in DECISION_KEYS}, "finals": finals}
