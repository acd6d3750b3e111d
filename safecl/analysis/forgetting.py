"""Forgetting split into the observation normaliser's part and the weights' part.

A policy is its weights and the normaliser that standardises its inputs. The normaliser keeps
learning on every task (``obs_normalizer = "running"``), so a penalty that anchors the weights
(EWC) anchors a function only while the inputs keep their scale. For each visit k of a run and
each earlier task T (visited before k, not the task of visit k), with j the latest visit of T
before k, three deterministic evaluations on T:

- ``then``: the snapshot of visit j with its own normaliser (what the run knew of T);
- ``now``: the snapshot of visit k with its own normaliser (what it knows now);
- ``old_normaliser``: visit k's weights with visit j's normaliser.

``forgetting = then - now``; ``normaliser_part = old_normaliser - now``, what putting the old
normaliser back recovers; the rest, ``then - old_normaliser``, is the weights' part. An agent's
normaliser share is the ratio of sums over its (run, visit, task) entries where it forgot,
:func:`normaliser_share`: sum normaliser_part / sum forgetting (a ratio of means, robust to the
entries that forget almost nothing), with a bootstrap interval over seeds. A share above 1 means
the old normaliser does better than the policy did then; below 0, the weights adapted to the new
scaling and the old normaliser hurts.

:func:`decompose_run` evaluates (the slow part, once per run, its result written as a CSV under
``<results>/derived/forgetting/``); :func:`combine` and :func:`normaliser_share` are pure.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from safecl import stats as S
from safecl.analysis import derived as DV
from safecl.acting.policy import LAST, Policy, list_policies, load_policy

EPISODES = 5
"""Deterministic episodes per evaluation (their seeds from :func:`safecl.acting.evaluate.episode_seed`,
the same for the three evaluations of an entry, so they compare on the same starts)."""
EVAL_SEED = 0

ENTRY_COLUMNS = ("visit", "task", "then_visit", "then", "now", "old_normaliser")
"""One row per (visit k, earlier task T): the three returns."""


@dataclass(frozen=True)
class Entry:
    """One (visit, earlier task) of a run: the visit whose snapshot is judged, the task, and the
    latest earlier visit of that task (whose snapshot and normaliser are the reference)."""

    visit: int
    task: str
    then_visit: int


def entries(visits: Sequence[str]) -> list[Entry]:
    """The entries of a run whose visits' tasks are ``visits`` in order (``visits[k]`` the task of
    visit k), e.g. ``("nominal", "back")`` -> [Entry(1, "nominal", 0)]."""
    out = []
    for k, current in enumerate(visits):
        latest: dict[str, int] = {}
        for j, task in enumerate(visits[:k]):
            latest[task] = j
        out += [Entry(k, task, j) for task, j in sorted(latest.items(), key=lambda kv: kv[1])
                if task != current]
    return out


def with_normaliser(policy: Policy, source: Policy) -> Policy:
    """``policy``'s weights behind ``source``'s observation normaliser."""
    return dataclasses.replace(policy, obs_mean=source.obs_mean.copy(), obs_var=source.obs_var.copy())


Evaluator = Callable[[Policy, str], float]
"""(policy, task) -> mean deterministic return."""


def default_evaluator(episodes: int = EPISODES, seed: int = EVAL_SEED) -> Evaluator:
    from safecl.acting.evaluate import evaluate_policy

    def evaluate(policy: Policy, task: str) -> float:
        result = evaluate_policy(policy, [task], episodes=episodes, seed=seed, deterministic=True,
                                 progress_bar=False)
        return float(np.mean(result.episodes[task]["return"]))

    return evaluate


def decompose_run(run_dir: str | Path, evaluate: Evaluator | None = None) -> pd.DataFrame:
    """The three returns of every entry of ``run_dir`` (columns :data:`ENTRY_COLUMNS`), from its
    visit snapshots; each ``then`` evaluated once however many entries share it."""
    evaluate = evaluate or default_evaluator()
    names = [n for n in list_policies(run_dir) if n != LAST]
    tasks = [name.split("-", 1)[1] for name in names]
    policies = {k: load_policy(run_dir, name) for k, name in enumerate(names)}
    then: dict[tuple[int, str], float] = {}
    rows = []
    for entry in entries(tasks):
        key = (entry.then_visit, entry.task)
        if key not in then:
            then[key] = evaluate(policies[entry.then_visit], entry.task)
        now = policies[entry.visit]
        rows.append({"visit": entry.visit, "task": entry.task, "then_visit": entry.then_visit,
                     "then": then[key], "now": evaluate(now, entry.task),
                     "old_normaliser": evaluate(with_normaliser(now, policies[entry.then_visit]),
                                                entry.task)})
    return pd.DataFrame(rows, columns=list(ENTRY_COLUMNS))


def combine(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` (:data:`ENTRY_COLUMNS`, any extra columns kept) with ``forgetting``,
    ``normaliser_part`` and ``weights_part`` (then - old_normaliser) added."""
    return frame.assign(forgetting=frame["then"] - frame["now"],
                        normaliser_part=frame["old_normaliser"] - frame["now"],
                        weights_part=frame["then"] - frame["old_normaliser"])


def normaliser_share(frame: pd.DataFrame, reps: int = 10_000, seed: int = 0) -> dict:
    """The share of forgetting the normaliser explains over ``frame``'s entries (a
    :func:`combine`d frame with a ``seed`` column), counting the entries that forgot
    (``forgetting > 0``): sum normaliser_part / sum forgetting. Returns ``share``, ``interval``
    (95% percentile bootstrap over seeds, resampling whole seeds:
    :func:`safecl.stats.ratio_interval`; NaN with fewer than :data:`safecl.stats.MIN_SEEDS`
    seeds), ``entries`` and ``seeds`` counted, and ``forgetting`` (the mean forgetting per
    entry)."""
    forgot = frame[frame["forgetting"] > 0]
    if forgot.empty:
        return {"share": float("nan"), "interval": (float("nan"), float("nan")), "entries": 0,
                "seeds": 0, "forgetting": float("nan")}
    sums = forgot.groupby("seed")[["normaliser_part", "forgetting"]].sum()
    share = float(sums["normaliser_part"].sum() / sums["forgetting"].sum())
    interval = S.ratio_interval(sums["normaliser_part"].to_numpy(), sums["forgetting"].to_numpy(),
                                reps=reps, seed=seed)
    return {"share": share, "interval": interval, "entries": int(len(forgot)),
            "seeds": int(len(sums)), "forgetting": float(forgot["forgetting"].mean())}


KIND = "forgetting"
"""Its folder under ``<results>/derived/`` (:mod:`safecl.analysis.derived`)."""


def derived_path(results: str | Path, run_dir: str | Path) -> Path:
    """Where the decomposition of ``run_dir`` (a folder under ``results``) is kept:
    ``<results>/derived/forgetting/<the run's path below results>.csv``."""
    return DV.derived_path(results, KIND, run_dir)


def cached_decomposition(results: str | Path, run_dir: str | Path, compute: bool = False,
                         evaluate: Evaluator | None = None) -> pd.DataFrame | None:
    """The decomposition of ``run_dir`` from its CSV; with ``compute``, evaluated and written
    first where the CSV is missing. None when missing and not computed."""
    return DV.cached_frame(results, KIND, run_dir,
                           (lambda: decompose_run(run_dir, evaluate)) if compute else None)


def study_runs(profile: str, results) -> list:
    """The finished-or-not run specs whose decompositions the chapters read: the studies of the
    registry (:mod:`safecl.studies`: the paper's, the working-EWC study's and the EWC frontier's,
    as they stand in ``results``), each run once."""
    from safecl.studies import STUDIES

    unique = {spec.hash: spec for study in STUDIES.values() for spec in study.runs(profile, results)}
    return list(unique.values())


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m safecl.analysis.forgetting``: decompose every finished run of the studies."""
    import argparse

    from tqdm.auto import tqdm

    from safecl.runfolder import run_status

    parser = argparse.ArgumentParser(
        prog="python -m safecl.analysis.forgetting",
        description="Evaluate each finished run's visit snapshots on the earlier tasks with their "
        "own and with the earlier normaliser (deterministic, %d episodes each) and keep the "
        "returns as <results>/derived/forgetting/<run>.csv; runs already decomposed are skipped."
        % EPISODES)
    parser.add_argument("--profile", default="paper", help="the studies' profile (default paper)")
    parser.add_argument("--results", default=None, help="results folder (default results/<profile>)")
    args = parser.parse_args(argv)
    results = Path(args.results or f"results/{args.profile}")
    todo = [spec.folder(results) for spec in study_runs(args.profile, results)]
    todo = [f for f in todo if f.is_dir() and run_status(f).get("state") == "finished"
            and not derived_path(results, f).exists()]
    for folder in tqdm(todo, unit="run", desc="forgetting"):
        cached_decomposition(results, folder, compute=True)
    print(f"{len(todo)} run(s) decomposed into {results / 'derived' / 'forgetting'}")



def share_by_label(folders_by_label: dict[str, list[Path]], results: str | Path) -> pd.DataFrame:
    """Per label: :func:`normaliser_share` over the decomposed runs among its folders (those whose
    CSV :func:`cached_decomposition` finds), with ``runs``, how many were decomposed."""
    rows = []
    for label, folders in folders_by_label.items():
        frames = []
        for k, folder in enumerate(folders):
            frame = cached_decomposition(results, folder)
            if frame is not None and len(frame):
                frames.append(frame.assign(seed=k))
        if not frames:
            continue
        share = normaliser_share(combine(pd.concat(frames, ignore_index=True)))
        low, high = share.pop("interval")
        rows.append({"label": label, "runs": len(frames), **share, "low": low, "high": high})
    return pd.DataFrame(rows, columns=["label", "runs", "share", "low", "high", "entries", "seeds",
                                       "forgetting"])


if __name__ == "__main__":
    main()
