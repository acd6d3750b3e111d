"""The authors' published logs, read as :class:`~safecl.metrics.runs.Run` objects.

Their logs carry no ``config.json``; the file list, the robots and the Safe EWC shaping weight
come from :mod:`safecl.paper_numbers`, and each run is given the config it would have had, so
the rest of the package reads their runs and ours alike.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import pandas as pd

from safecl import paper_numbers as _paper
from safecl.metrics.runs import Run, infer_from_name, load_run
from safecl.metrics.summary import evaluate_runs, tidy
from safecl.study import PAPER_EPOCHS_PER_TASK, PAPER_SEQUENCE, ROBOTS

def load_published_runs(reference_dir: str | Path, robot: str) -> dict[str, list[Run]]:
    """The authors' published logs of one robot: ``{agent: [Run per seed]}`` (Safe EWC unshaped)."""
    ref = Path(reference_dir)
    if robot not in _paper.PUBLISHED_LOG_FILES:
        raise ValueError(f"unknown robot {robot!r}; published logs exist for "
                         f"{', '.join(_paper.PUBLISHED_LOG_FILES)}")
    out = {}
    for agent, files in _paper.PUBLISHED_LOG_FILES[robot].items():
        w = _paper.PUBLISHED_SHAPED_COST_WEIGHT.get(agent, 0.0)
        runs = []
        for f in files:
            run = load_run(ref / f, shaped_cost_weight=w)
            run.config = {"robot": robot, "algo": agent, "seed": infer_from_name(run.name)[2]}
            runs.append(run)
        out[agent] = runs
    return out


def published_metrics(
    reference_dir: str | Path,
    robots: Sequence[str] = ROBOTS,
    convention: str = "paper",
    ddof: int = 0,
) -> pd.DataFrame:
    """Tidy metrics of the authors' published logs (paper sequence, 50 epochs per task)."""
    agg = {}
    for robot in robots:
        for agent, runs in load_published_runs(reference_dir, robot).items():
            agg[(agent, robot)] = evaluate_runs(
                runs, PAPER_SEQUENCE, PAPER_EPOCHS_PER_TASK, convention, ddof=ddof
            )
    return tidy(agg)


def load_published_lambda_runs(reference_dir: str | Path) -> dict[float, Run]:
    """The lambda-study logs, ``{lambda: Run}`` (nominal then back, 50 epochs each)."""
    ref = Path(reference_dir)
    out = {}
    for lam, f in _paper.LAMBDA_LOG_FILES.items():
        run = load_run(ref / f)
        run.config = {"robot": "halfcheetah", "algo": "ppo-ewc", "ewc_lambda": lam,
                      "schedule": {"tasks": list(_paper.LAMBDA_SEQUENCE),
                                   "steps_per_task": 1_000_000},
                      "steps_per_epoch": 20_000}
        out[lam] = run
    return out
