"""What the book's notebooks call: make sure a study's runs exist, load them, say at what scale.

Notebooks hold narrative and parameters; every computation they show goes through here,
:mod:`safecl.metrics` and :mod:`safecl.reporting.plots`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import pandas as pd

from safecl import columns as C
from safecl import metrics as M
from safecl.algorithms import uses_ewc
from safecl.config import TrainConfig
from safecl.grid.specs import RunSpec
from safecl.paths import project_root
from safecl.runfolder import RunFolder, run_sittings
from safecl.studies.progress import logged_seconds


def default_results_dir(profile: str) -> Path:
    return project_root() / "results" / profile


def published_logs_dir(reference_dir: str | Path | None = None) -> Path | None:
    """The folder of a verified copy of the authors' published logs, or ``None`` when there is none.

    ``reference_dir`` (a notebook parameter) names a copy; without it the usual places are
    looked in (:func:`safecl.reference.find_logs`). Nothing is downloaded here: ``make book``
    and ``safecl reference fetch`` do that.
    """
    from safecl import reference

    return reference.find_logs(reference_dir)


def published_logs_missing() -> str:
    """The note a chapter shows in place of a comparison when the published logs are missing."""
    from safecl import reference

    return f"*The authors' published logs are not available here: {reference.HOW_TO_GET}.*"


def followup_logs_dir(followup_dir: str | Path | None = None) -> Path | None:
    """The folder of a verified copy of the follow-up study's logs (:mod:`safecl.followup`), or
    ``None``: as :func:`published_logs_dir`, for the source ``followup``."""
    from safecl import reference

    return reference.find_logs(followup_dir, source=reference.FOLLOWUP)


def followup_logs_missing() -> str:
    """The note a chapter shows in place of what needs the follow-up's logs when they are missing."""
    from safecl import reference

    return f"*The follow-up study's logs are not available here: {reference.FOLLOWUP.how_to_get}.*"


def _is_repository(folder: Path) -> bool:
    return (folder / "_config.yml").exists() and (folder / "safecl").is_dir()


def shown_path(path: str | Path) -> str:
    """``path`` as a chapter shows it: relative to the repository, never this machine's layout.

    The repository is the one this package lies in or, when the package is imported from
    elsewhere (an installed copy building another checkout's book), the one around the working
    folder."""
    path = Path(path).resolve()
    here = Path.cwd().resolve()
    roots = [project_root().resolve()] + [p for p in (here, *here.parents) if _is_repository(p)][:1]
    for root in roots:
        try:
            return path.relative_to(root).as_posix()
        except ValueError:
            continue
    return f"<outside the repository>/{path.name}"


def load_runs(specs: Sequence[RunSpec], results: str | Path,
              finished_only: bool = False) -> dict[str, list[M.Run]]:
    """``{algo: [Run per seed]}`` of the runs of ``specs`` that have a log; with
    ``finished_only``, only the finished ones (the metrics need every task visit)."""
    runs: dict[str, list[M.Run]] = {}
    for spec in specs:
        folder = RunFolder(spec.folder(results))
        if not folder.progress_path.exists():
            continue
        if finished_only and folder.status()["state"] != "finished":
            continue
        runs.setdefault(spec.config.algo, []).append(M.load_run(folder.path, name=spec.name))
    return runs


MAX_NAMED = 8
"""The most not-started runs a chapter names one by one; past it, the first few and a count."""


def study_progress(specs: Sequence[RunSpec], results: str | Path, max_named: int = MAX_NAMED,
                   count: bool = True) -> str:
    """Markdown: how many of ``specs`` are finished, and which are partial (with their epochs)
    or missing, so a chapter built from an unfinished study names what it lacks (the partial
    ones always; of the missing ones the first ``max_named`` and how many more). Without
    ``count``, only the names (beside a count given already:
    :meth:`safecl.studies.StudyRuns.progress`)."""
    from safecl.runfolder import run_status

    finished, partial, missing = [], [], []
    for spec in specs:
        status = run_status(spec.folder(results))
        if status["state"] == "finished":
            finished.append(spec.name)
        elif status.get("epoch"):
            partial.append(f"{spec.name} ({status['epoch']}/{spec.config.total_epochs} epochs)")
        else:
            missing.append(spec.name)
    text = f"**{len(finished)} of {len(specs)} runs finished.**" if count else ""
    if partial:
        text += f" Not finished yet, left out of the tables and figures: {', '.join(partial)}."
    if missing:
        named = missing[:max_named]
        more = f" and {len(missing) - len(named)} more" if len(missing) > len(named) else ""
        listed = f" ({', '.join(named)}{more})" if named else ""
        text += f" Not started: {len(missing)} run{'s' if len(missing) != 1 else ''}{listed}."
    if len(finished) < len(specs):
        text += " (`safecl grid --status` shows the same; `safecl grid` carries the study on.)"
    return text.strip()


DOWNLOADS = "data"
"""The folder of the built book (beside ``videos/``) that holds a chapter's downloadable tables:
``book/generated/media/data/``, copied to the HTML root by ``html_extra_path``."""


def per_seed_metrics(runs_by_label: Mapping[str, Sequence[M.Run]],
                     conventions: Sequence[str] = ("paper", "clean")) -> pd.DataFrame:
    """Every run's metrics, one row per (agent, seed, convention, task, metric): what a chapter's
    tables average over seeds, for a reader to recompute them."""
    rows = []
    for label, runs in runs_by_label.items():
        for run in runs:
            config = run.config or {}
            for convention in conventions:
                for task, values in M.task_metrics(run, convention=convention).items():
                    rows += [{"agent": label, "algo": config.get("algo"), "seed": config.get("seed"),
                              "run": run.name, "convention": convention, "task": task,
                              "metric": metric, "value": value} for metric, value in values.items()]
    return pd.DataFrame(rows, columns=["agent", "algo", "seed", "run", "convention", "task",
                                       "metric", "value"])


def download(frame: pd.DataFrame, name: str, what: str) -> str:
    """Write ``frame`` as ``<name>.csv`` among the book's downloads; a Markdown link to it from a
    chapter page (``book/generated/<page>.html``).

    The book is the one whose ``notebooks/`` the chapter runs in (the book executes every notebook
    there), else the repository of this package: a copy of the repository built with another
    checkout's installed package still gets its own downloads."""
    here = Path.cwd().parent
    book = here if (here / "_config.yml").exists() and (here / "notebooks").is_dir() else project_root()
    folder = book / "book" / "generated" / "media" / DOWNLOADS
    folder.mkdir(parents=True, exist_ok=True)
    frame.to_csv(folder / f"{name}.csv", index=False)
    return f"[{what} (CSV, {len(frame):,} rows)](../../{DOWNLOADS}/{name}.csv)"


def seeds_used(runs: dict[str, list[M.Run]]) -> str:
    """The seeds a table is made of: ``"seeds 0, 1, 2 of every agent"`` when all agents share
    them, else per agent, ``"CPO seeds 0, 1, 2; PPO+EWC seed 0"``."""
    by_agent = {algo: sorted(int(r.config["seed"]) for r in rs if "seed" in r.config)
                for algo, rs in runs.items()}

    def seeds(values: list[int]) -> str:
        return f"seed{'s' if len(values) != 1 else ''} {', '.join(map(str, values)) or '?'}"

    if not by_agent:
        return "no finished runs"
    shared = {tuple(v) for v in by_agent.values()}
    if len(by_agent) > 1 and len(shared) == 1:
        return f"{seeds(list(shared.pop()))} of every agent"
    return "; ".join(f"{M.agent_label(algo)} {seeds(v)}" for algo, v in by_agent.items())


@dataclass(frozen=True)
class Scale:
    """The scale a table or figure was made at, for its caption."""

    profile: str
    config: TrainConfig
    seeds: tuple[int, ...]

    def __str__(self) -> str:
        c = self.config
        seeds = ", ".join(map(str, self.seeds))
        return (f"profile {self.profile}: {len(c.tasks)} tasks x {c.steps_per_task:,} steps "
                f"= {c.total_steps:,} environment steps per run, {c.num_envs} envs x "
                f"{c.steps_per_env:,} steps per epoch ({c.epochs_per_task} epochs per task), "
                f"{len(self.seeds)} seed(s) ({seeds}), fault model {c.fault_model}")

    @property
    def short(self) -> str:
        """The scale in a few words, for captions under a page that states it in full:
        ``"8 tasks x 1M steps"``."""
        steps = self.config.steps_per_task
        size = f"{steps / 1e6:g}M" if steps >= 1_000_000 else f"{steps:,}"
        return f"{len(self.config.tasks)} tasks x {size} steps"


def study_scale(specs: Sequence[RunSpec], profile: str) -> Scale:
    seeds = tuple(sorted({s.config.seed for s in specs}))
    return Scale(profile, specs[0].config, seeds)


def study_metrics(runs_by_algo: dict[str, list[M.Run]], robot: str, convention: str = "clean",
                  ddof: int = 0) -> pd.DataFrame:
    """The tidy per-task metrics frame of one robot's study (one row per agent, task, metric)."""
    aggregated = {algo: M.evaluate_runs(runs, convention=convention, ddof=ddof)
                  for algo, runs in runs_by_algo.items()}
    return M.tidy(aggregated, robot=robot)


def phase_timings(runs_by_algo: dict[str, list[M.Run]]) -> pd.DataFrame:
    """Mean seconds per epoch in each phase of the loop, per algorithm (from ``Time/*``).

    Phases: physics (``Time/Env``), inference and buffer (``Time/Inference``: policy, values,
    normalisation, storage), update, Fisher, evaluation, and the rest (logging, checkpoints).
    """
    rows = []
    for algo, runs in runs_by_algo.items():
        df = pd.concat([r.progress for r in runs])
        phases = {
            "physics": df[C.TIME_ENV].mean(),
            "inference + buffer": df[C.TIME_INFERENCE].mean(),
            "update": df[C.TIME_UPDATE].mean(),
            "Fisher": df[C.TIME_FISHER].mean(),
            "evaluation": df[C.TIME_EVAL].mean(),
        }
        phases["logging + other"] = max(df[C.TIME_TOTAL].mean() - sum(phases.values()), 0.0)
        rows.append({"algo": algo, **phases})
    return pd.DataFrame(rows).set_index("algo")


def single_env_rate(robot: str, steps: int = 5000, seed: int = 0) -> float:
    """Steps per second of one environment with random actions, in this process (the physics
    limit on one core; :func:`safecl.reporting.bench.raw_env_rate` times several processes at once)."""
    from safecl.reporting.bench import random_actions, step_through
    from safecl.envs import make_env

    env = make_env(robot)
    env.reset(seed=seed)
    rate = steps / step_through(env, random_actions(env, steps, seed))
    env.close()
    return rate


def run_times(results: str | Path, group: str = "study") -> pd.DataFrame:
    """The committed runs of a results folder by robot and algorithm: how many finished runs, how
    many of them trained some epochs in a batch of seeds (their sittings say so,
    :mod:`safecl.training.seed_batch`), their wall time each by their own epoch clocks
    (``Time/Total`` summed, a batched epoch's update counted as the run's share; min and max
    over runs) and their folder size (mean), read from the folders under ``<results>/<group>``."""
    rows = []
    for folder in sorted(Path(results, group).glob("*/*/seed*-*")):
        run = RunFolder(folder)
        if not run.is_finished():
            continue
        size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
        frozen = run.document().get("ewc_anchor") == "frozen"
        algo = folder.parts[-2] + (" (working EWC)" if frozen and uses_ewc(folder.parts[-2]) else "")
        batched = any(s.get("seed_batch") for s in run_sittings(folder) if isinstance(s, dict))
        rows.append({"robot": folder.parts[-3], "algo": algo,
                     "minutes": logged_seconds(folder) / 60, "MB": size / 1e6, "batched": batched})
    if not rows:
        return pd.DataFrame(columns=["robot", "agent", "runs", "in seed batches", "minutes per run",
                                     "MB per run"])
    frame = pd.DataFrame(rows)
    grouped = frame.groupby(["robot", "algo"], sort=False)
    return pd.DataFrame({
        "robot": [M.ROBOT_LABELS.get(r, r) for r, _ in grouped.groups],
        "agent": [M.agent_label(a.split(" (")[0]) + a[len(a.split(" (")[0]):] for _, a in grouped.groups],
        "runs": grouped.size().to_numpy(),
        "in seed batches": grouped["batched"].sum().astype(int).to_numpy(),
        "minutes per run": [f"{g.minutes.min():.1f} to {g.minutes.max():.1f}" for _, g in grouped],
        "MB per run": [f"{g.MB.mean():.2f}" for _, g in grouped],
    })
