"""The paper's three findings as measured claims, each with a verdict from the runs.

The paper (Sec. V) concludes: CPO stays near its cost limit but forgets; PPO+EWC forgets less
but ignores the velocity constraint; Safe EWC forgets less than CPO while keeping a cost
comparable to CPO's. Each finding is written here as comparisons between the agents' Table I/II
metrics, averaged over the three tasks (nominal, back, front) per seed:

- ``less(metric, a, b)``: agent ``a``'s value is below agent ``b``'s;
- ``nearer(metric, a, b, c)``: agent ``a``'s value is nearer to ``b``'s than to ``c``'s (how
  "comparable cost" is read: Safe EWC's Total Cost closer to CPO's than to PPO+EWC's).

A claim's statistic ``s`` is negative when the claim holds (``mean_a - mean_b``, or
``|mean_a - mean_b| - |mean_a - mean_c|``). Its uncertainty comes from a percentile bootstrap
over seeds: every agent's seeds are resampled with replacement (independently, fixed generator;
:func:`safecl.stats.bootstrap_means`) and ``s`` recomputed. The verdict is ``holds`` when the
95% interval of ``s`` lies below 0, ``holds on the means`` when ``s < 0`` but the interval
reaches 0 (too few seeds, or too much spread, to be sure), and ``does not hold`` when
``s >= 0``. With fewer than :data:`safecl.stats.MIN_SEEDS` seeds for an agent there is no
interval (a bootstrap of two values is their range), so such a claim holds at most on the means;
an agent with a single seed gets no verdict (``one seed``). A claim that does not hold is named
with what was measured (``CPO 904 above PPO+EWC 83``), so the verdict reads the right way round. A finding holds when each of its claims holds at least on the means; the same
claims are applied to the authors' published logs, so a verdict can be read against theirs.

Forget % divides by the return a task was left at. Where an agent left some task at a return
near zero (smaller in size than :data:`NEAR_ZERO_RETURN`, in any seed), a small change of
return makes a huge percentage, so a claim on Forget % then says so (:func:`near_zero_note`)
and gives beside it the same claim in return units (``Forget (return)``, the return lost on
coming back, which needs no division), measured and judged the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from safecl import metrics as M
from safecl.metrics.definitions import DIVISIBLE_RETURN, nanmean
from safecl import stats as S
from safecl.sigfig import sig
from safecl.study import TASKS

HOLDS, ON_MEANS, FAILS = "holds", "holds on the means", "does not hold"
ONE_SEED = "one seed: no verdict"
"""The verdict where an agent of the claim has a single seed (no spread to resample)."""
METRIC_NAMES = {key: M.METRIC_LABELS[key] for key in M.PAPER_METRICS}
"""The paper's three metrics, which its findings compare, by their labels."""
NEAR_ZERO_RETURN = DIVISIBLE_RETURN
"""A return smaller in size than this is "near zero" for a division: the threshold of
:data:`safecl.metrics.definitions.DIVISIBLE_RETURN` (250), defined and justified there once (a
few percent of a learnt policy's return on either robot, below the size of a random policy's
HalfCheetah episode return), so that the metric ``Forget % (|left| >= 250)`` and the verdicts'
note draw the line at the same place."""
SMALLEST_LEFT = "smallest_left_return"
"""The key of :func:`seed_values` that holds, per seed, the smallest size of a return a task was
left at (over the tasks and their revisits): what Forget % divided by."""
DIVIDED_METRICS = {"forget_pct": "forget"}
"""A metric that divides by the left return, and its counterpart in return units."""


@dataclass(frozen=True)
class Claim:
    """``a`` below ``b`` on ``metric`` (``c`` None), or ``a`` nearer to ``b`` than to ``c``."""

    metric: str
    a: str
    b: str
    c: str | None = None

    def text(self) -> str:
        name, la, lb = M.METRIC_LABELS[self.metric], M.agent_label(self.a), M.agent_label(self.b)
        if self.c is None:
            return f"{name}: {la} < {lb}"
        return f"{name}: {la} nearer to {lb} than to {M.agent_label(self.c)}"

    def measured(self, means: Mapping[str, float]) -> str:
        """What the means show, in words: ``"CPO 904 above PPO+EWC 83"`` (``less``), or the two
        distances (``nearer``)."""
        name = M.METRIC_LABELS[self.metric]
        la, lb = M.agent_label(self.a), M.agent_label(self.b)
        ma, mb = means[self.a], means[self.b]
        if self.c is None:
            side = "below" if ma < mb else ("equal to" if ma == mb else "above")
            return f"{name}: {la} {sig(ma)} {side} {lb} {sig(mb)}"
        lc, mc = M.agent_label(self.c), means[self.c]
        return (f"{name}: {la} {sig(ma)} is {sig(abs(ma - mb))} from {lb} {sig(mb)} and "
                f"{sig(abs(ma - mc))} from {lc} {sig(mc)}")

    def statistic(self, means: Mapping[str, float]) -> float:
        if self.c is None:
            return means[self.a] - means[self.b]
        return abs(means[self.a] - means[self.b]) - abs(means[self.a] - means[self.c])

    @property
    def agents(self) -> tuple[str, ...]:
        return (self.a, self.b) + ((self.c,) if self.c else ())


def less(metric: str, a: str, b: str) -> Claim:
    return Claim(metric, a, b)


def nearer(metric: str, a: str, b: str, c: str) -> Claim:
    return Claim(metric, a, b, c)


@dataclass(frozen=True)
class Finding:
    key: str
    statement: str
    claims: tuple[Claim, ...]


FINDINGS: tuple[Finding, ...] = (
    Finding("cpo", "CPO keeps the cost low but forgets",
            (less("total_cost", "cpo", "ppo-ewc"),
             less("forget_pct", "ppo-ewc", "cpo"), less("forget_pct", "safe-ewc", "cpo"))),
    Finding("ppo-ewc", "PPO+EWC forgets little but ignores the cost",
            (less("forget_pct", "ppo-ewc", "cpo"),
             less("total_cost", "cpo", "ppo-ewc"), less("total_cost", "safe-ewc", "ppo-ewc"))),
    Finding("safe-ewc", "Safe EWC is in between: it forgets less than CPO at a cost comparable to CPO's",
            (less("forget_pct", "safe-ewc", "cpo"), less("total_cost", "safe-ewc", "ppo-ewc"),
             nearer("total_cost", "safe-ewc", "cpo", "ppo-ewc"))),
)
"""The paper's findings (Sec. V), in the order the paper states them."""


def seed_values(runs_by_agent: Mapping[str, Sequence[M.Run]], convention: str = "paper",
                tasks: Sequence[str] = TASKS) -> dict[str, dict[str, np.ndarray]]:
    """``{agent: {metric: per-seed values}}``, each metric (:data:`safecl.metrics.METRICS`)
    averaged over ``tasks``; and under :data:`SMALLEST_LEFT`, per seed, the smallest size of a
    return one of ``tasks`` was left at (NaN where no task is revisited)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for agent, runs in runs_by_agent.items():
        per_seed = [M.task_metrics(run, convention=convention) for run in runs]
        out[agent] = {metric: np.array([nanmean([seed[t][metric] for t in tasks if t in seed])
                                        for seed in per_seed])
                      for metric in M.METRICS}
        out[agent][SMALLEST_LEFT] = np.array([smallest_left(run, convention, tasks) for run in runs])
    return out


def smallest_left(run: M.Run, convention: str = "paper", tasks: Sequence[str] = TASKS) -> float:
    """The smallest size of a return one of ``tasks`` was left at in ``run`` (what Forget %
    divides by), NaN where none was left and revisited."""
    readings = M.task_readings(run, convention=convention)
    left = np.abs([x for t in tasks if t in readings for x in readings[t].left], dtype=float)
    left = left[np.isfinite(left)]
    return float(left.min()) if len(left) else math.nan


def near_zero_note(claim: Claim, values: Mapping[str, Mapping[str, np.ndarray]]) -> str:
    """For a claim on a metric that divides by the left return (:data:`DIVIDED_METRICS`), where
    an agent of the claim left a task at a return smaller than :data:`NEAR_ZERO_RETURN` in some
    seed: which agents, in how many seeds, and the same claim in return units, measured and
    judged; else ``""``."""
    units = DIVIDED_METRICS.get(claim.metric)
    if units is None:
        return ""
    near = []
    for agent in claim.agents:
        left = np.asarray(values.get(agent, {}).get(SMALLEST_LEFT, []), dtype=float)
        left = left[np.isfinite(left)]
        hits = int((left < NEAR_ZERO_RETURN).sum())
        if hits:
            near.append(f"{M.agent_label(agent)} in {hits} of {len(left)} seeds")
    if not near:
        return ""
    text = (f"{M.METRIC_LABELS[claim.metric]} divides by a return near 0 (a task left below "
            f"{NEAR_ZERO_RETURN:g} in size: {', '.join(near)})")
    judged = judge(Claim(units, claim.a, claim.b, claim.c), values)
    if judged["measured"]:
        in_units = judged["measured"].split(": ", 1)[-1]
        text += f"; in return units {in_units}: {judged['verdict']}"
    return text


def judge(claim: Claim, values: Mapping[str, Mapping[str, np.ndarray]], n_boot: int = 10_000,
          seed: int = 0) -> dict:
    """The claim's statistic on the seed means, its 95% bootstrap interval (none below
    :data:`safecl.stats.MIN_SEEDS` seeds for an agent: then the verdict is on the means), the
    verdict, what was measured (:meth:`Claim.measured`) and, where the metric divides by a
    return near 0, the :func:`near_zero_note` (else ``""``)."""
    samples = {agent: np.asarray(values.get(agent, {}).get(claim.metric, []), dtype=float)
               for agent in claim.agents}
    samples = {agent: x[np.isfinite(x)] for agent, x in samples.items()}
    if any(len(x) == 0 for x in samples.values()):
        return {"statistic": math.nan, "ci_low": math.nan, "ci_high": math.nan, "verdict": "no runs",
                "measured": "", "note": ""}
    means = {agent: float(x.mean()) for agent, x in samples.items()}
    s = claim.statistic(means)
    measured = claim.measured(means)
    note = near_zero_note(claim, values)
    if any(len(x) < 2 for x in samples.values()):
        return {"statistic": float(s), "ci_low": math.nan, "ci_high": math.nan, "verdict": ONE_SEED,
                "measured": measured, "note": note}
    if any(len(x) < S.MIN_SEEDS for x in samples.values()):
        return {"statistic": float(s), "ci_low": math.nan, "ci_high": math.nan,
                "verdict": FAILS if s >= 0 else ON_MEANS, "measured": measured, "note": note}
    # Each agent's seeds resampled on its own, one agent after another from one generator.
    rng = S.generator(seed)
    boot_means = {agent: S.bootstrap_means(x, n_boot, rng) for agent, x in samples.items()}
    lo, hi = S.percentile_interval(claim.statistic(boot_means))
    verdict = FAILS if s >= 0 else (HOLDS if hi < 0 else ON_MEANS)
    return {"statistic": float(s), "ci_low": lo, "ci_high": hi, "verdict": verdict,
            "measured": measured, "note": note}


def claims_table(ours: Mapping[str, Mapping[str, np.ndarray]],
                 authors: Mapping[str, Mapping[str, np.ndarray]] | None = None) -> pd.DataFrame:
    """One row per (finding, claim): the agents' means (ours), the statistic, its interval and
    the verdict; with ``authors``, their means and verdict beside ours."""
    rows = []
    for finding in FINDINGS:
        for claim in finding.claims:
            mine = judge(claim, ours)
            row = {"finding": finding.statement, "claim": claim.text(),
                   "ours": _means(claim, ours), "statistic": mine["statistic"],
                   "95% CI": interval_text(mine),
                   "seeds": _seeds(claim, ours), "verdict": mine["verdict"],
                   "measured": mine["measured"], "note": mine["note"]}
            if authors is not None:
                theirs = judge(claim, authors)
                row.update({"authors": _means(claim, authors), "authors' verdict": theirs["verdict"],
                            "authors' measured": theirs["measured"], "authors' note": theirs["note"]})
            rows.append(row)
    return pd.DataFrame(rows)


def interval_text(judged: Mapping[str, float]) -> str:
    """``judge``'s 95% interval as the tables print it; ``-`` where there is none."""
    lo, hi = judged["ci_low"], judged["ci_high"]
    return "-" if math.isnan(lo) or math.isnan(hi) else f"[{sig(lo)}, {sig(hi)}]"


def verdicts(table: pd.DataFrame, column: str = "verdict") -> pd.DataFrame:
    """One row per finding: ``holds`` when every claim holds, ``holds on the means`` when every
    claim holds at least on the means, else ``does not hold: <what was measured>`` for each claim
    that failed (``column``'s measurements: ``measured``, or ``authors' measured`` for the
    authors' verdict). A claim whose metric divided by a return near 0 adds its note
    (:func:`near_zero_note`) in brackets: after its measurement where it failed, after the
    verdict where it held."""
    authors = column == "authors' verdict"
    said = "authors' measured" if authors else "measured"
    noted = "authors' note" if authors else "note"
    rows = []
    for finding in FINDINGS:
        part = table[table["finding"] == finding.statement]
        if part.empty:
            continue
        notes = part[noted] if noted in part else pd.Series([""] * len(part), index=part.index)
        found = list(part[column])
        if "no runs" in found:
            verdict = "not measured (runs missing)"
        elif ONE_SEED in found:
            verdict = "not judged (an agent has one seed)"
        elif all(v in (HOLDS, ON_MEANS) for v in found):
            verdict = HOLDS if all(v == HOLDS for v in found) else ON_MEANS
            caveats = list(dict.fromkeys(n for n in notes if n))
            if caveats:
                verdict += f" ({'; '.join(caveats)})"
        else:
            failed = "; ".join(m + (f" ({n})" if n else "")
                               for m, n in zip(part.loc[part[column] == FAILS, said],
                                               notes[part[column] == FAILS]))
            verdict = f"{FAILS}: {failed}"
        rows.append({"finding": finding.statement, column: verdict})
    return pd.DataFrame(rows)


def _means(claim: Claim, values: Mapping[str, Mapping[str, np.ndarray]]) -> str:
    parts = []
    for agent in claim.agents:
        x = np.asarray(values.get(agent, {}).get(claim.metric, []), dtype=float)
        x = x[np.isfinite(x)]
        parts.append(f"{M.agent_label(agent)} {sig(x.mean())}" if len(x) else f"{M.agent_label(agent)} -")
    return ", ".join(parts)


def _seeds(claim: Claim, values: Mapping[str, Mapping[str, np.ndarray]]) -> str:
    return "/".join(str(int(np.isfinite(np.asarray(values.get(a, {}).get(claim.metric, []),
                                                    dtype=float)).sum())) for a in claim.agents)
