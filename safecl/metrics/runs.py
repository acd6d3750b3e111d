"""Reading training runs: a per-epoch log, its ``config.json``, and the run folders under a path.

A training log is a ``progress.csv`` with one row per epoch. Two flavours are read:

- the SafePO/OmniSafe format of the authors' published logs: ``Metrics/EpRet``, ``Metrics/EpCost``
  and ``Metrics/EpLen`` (means over the last 20 finished episodes, a window that crosses epoch and
  task boundaries), ``Train/Epoch`` (1-based), ``Train/TotalSteps``, losses and timings;
- this project's logs, which add ``Task/Name``, ``Task/Index`` (0-based position in the sequence),
  ``Task/Visit`` (0-based visit count of the task), ``Metrics/WindowPure`` (1 when every episode of
  the 20-episode window finished during the current visit), ``Episodes/Finished``,
  ``Episodes/EpRet`` and ``Episodes/EpCost`` (means over the episodes finished in the epoch, NaN
  when none), ``Metrics/EpRetShaped`` and per-task evaluations ``Eval/<task>/EpRet`` and
  ``Eval/<task>/EpCost`` (NaN in epochs without evaluation). A run folder also holds
  ``config.json`` (robot, algo, seed, schedule, steps per epoch).

Everything downstream (the task layout, the metrics, the figures) takes a :class:`Run`, so the
checks on a log (required columns, numbers, shaping undone) happen once, here.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from safecl.columns import (
    COST,
    COST_SAFEPO,
    EPISODES_PREFIX,
    EPOCH,
    EVAL_PREFIX,
    METRICS_PREFIX,
    RETURN,
    RETURN_SAFEPO,
    RETURN_SHAPED,
    TASK_INDEX,
    TASK_NAME,
    TOTAL_STEPS,
    TRAIN_PREFIX,
)
from safecl.metrics.labels import agent_key
from safecl.runfolder import PROGRESS_NAME, RunFolder, read_progress_frame

AUTHORS_COLUMN = {RETURN_SAFEPO: RETURN, COST_SAFEPO: COST}
"""Our column -> the authors' column holding the same quantity: their ``Metrics/EpRet`` is what
we log as ``Metrics/EpRetSafePO`` (the epoch's mean, over its episode ends, of the 20-episode
window; our ``Metrics/EpRet`` is that window at the epoch's end)."""

REQUIRED_COLUMNS = (RETURN, COST)
"""Columns every log must have: the episode-window return and cost."""


@dataclass
class Run:
    """One training run: its per-epoch log, its configuration (may be empty) and a name."""

    progress: pd.DataFrame
    config: dict = field(default_factory=dict)
    name: str = ""
    path: Path | None = None

    @property
    def sequence(self) -> tuple[str, ...] | None:
        """Task sequence from ``config.json`` (``schedule.tasks``), else from the log's Task columns."""
        tasks = (self.config.get("schedule") or {}).get("tasks")
        if tasks:
            return tuple(str(t) for t in tasks)
        return sequence_from_log(self.progress)

    @property
    def steps_per_epoch(self) -> int | None:
        """Environment steps per epoch, from the config or the log's ``Train/TotalSteps``."""
        spe = self.config.get("steps_per_epoch")
        if spe:
            return int(spe)
        return steps_per_epoch_from_log(self.progress)

    @property
    def steps_per_task(self) -> int | None:
        spt = (self.config.get("schedule") or {}).get("steps_per_task")
        return int(spt) if spt else None

    @property
    def epochs_per_task(self) -> int | None:
        """``steps_per_task / steps_per_epoch`` from the config (None when unknown)."""
        spt = self.steps_per_task
        spe = self.config.get("steps_per_epoch")
        if not spt or not spe:
            return None
        if int(spt) % int(spe):
            raise ValueError(
                f"run {self.name!r}: steps_per_task {spt} is not a multiple of steps_per_epoch {spe}"
            )
        return int(spt) // int(spe)

    @property
    def total_epochs(self) -> int | None:
        """The epochs the run's config asks for (``total_epochs``, else epochs per task times the
        number of tasks); None without a config that says."""
        if self.config.get("total_epochs"):
            return int(self.config["total_epochs"])
        if not self.config or not self.sequence:
            return None
        epochs = self.epochs_per_task
        return epochs * len(self.sequence) if epochs else None

    @property
    def unfinished(self) -> str | None:
        """Why the run is not finished (``"98 of 400 epochs"``: its log is shorter than its
        config asks), or None when it is, or when it has no config to tell. The readers leave
        such runs out: a metric over a visit the run never reached has no value, and a curve
        over seeds would stop where the shortest run stopped."""
        total = self.total_epochs
        if total is None or len(self.progress) >= total:
            return None
        return f"{len(self.progress)} of {total} epochs"

    @property
    def agent(self) -> str | None:
        algo = self.config.get("algo") or self.config.get("agent")
        return agent_key(algo) if algo else infer_from_name(self.name)[0]

    @property
    def robot(self) -> str | None:
        robot = self.config.get("robot")
        return str(robot).lower() if robot else infer_from_name(self.name)[1]

    @property
    def seed(self) -> int | None:
        if self.config.get("seed") is not None:
            return int(self.config["seed"])
        return infer_from_name(self.name)[2]

    @property
    def identity(self) -> str:
        """A digest of the log's content: the same run given twice has the same one."""
        digest = hashlib.sha256(pd.util.hash_pandas_object(self.progress, index=True).values.tobytes())
        return digest.hexdigest()


def gaps_warning(run: Run, columns: Sequence[str] = (RETURN, COST)) -> str | None:
    """A one-line warning when ``columns`` lack values after their first one, else None.

    The episode-window means are empty only before the first episode ends; a gap later means a
    damaged or hand-edited log, whose epochs the metrics would otherwise skip without a word.
    """
    gaps: list[int] = []
    for col in columns:
        if col not in run.progress.columns:
            continue
        values = run.progress[col].to_numpy(dtype=float)
        finite = np.flatnonzero(np.isfinite(values))
        if len(finite):
            gaps += [int(i) for i in np.flatnonzero(~np.isfinite(values[finite[0]:])) + finite[0]]
    if not gaps:
        return None
    rows = sorted(set(gaps))
    if EPOCH in run.progress.columns:
        epochs = run.progress[EPOCH].to_numpy()[rows]
    else:
        epochs = np.array(rows) + 1
    shown = ", ".join(str(int(e)) for e in epochs[:8]) + (", ..." if len(rows) > 8 else "")
    return (f"{run.path or run.name}: {len(rows)} epoch(s) without a value in {' or '.join(columns)} "
            f"after the first episode (epochs {shown}); they are left out of the metrics")


def infer_from_name(name: str) -> tuple[str | None, str | None, int | None]:
    """Agent, robot and seed from a published-log file name such as ``ppo_ewc_cheetah3``."""
    low = name.lower()
    agent = None
    for pattern, key in (
        ("ppo_lag_ewc", "ppo-lag-ewc"), ("ppo_lag", "ppo-lag"), ("safe_ewc", "safe-ewc"),
        ("ppo_ewc", "ppo-ewc"), ("cpo_ewc", "cpo-ewc"), ("cpo", "cpo"), ("trpo", "trpo"),
        ("ppo", "ppo"),
    ):
        if pattern in low or pattern.replace("_", "-") in low:
            agent = key
            break
    robot = "halfcheetah" if "cheetah" in low else ("ant" if re.search(r"(^|[_\-])ant", low) else None)
    m = re.search(r"(\d+)$", low)
    seed = int(m.group(1)) if m else None
    return agent, robot, seed


def _progress_file(path: str | Path) -> Path:
    p = Path(path)
    if p.is_dir():
        f = RunFolder(p).progress_path
        if not f.is_file():
            raise FileNotFoundError(f"{p} is a folder without a progress.csv")
        return f
    if not p.is_file():
        raise FileNotFoundError(f"no such progress log: {p}")
    return p


def check_progress(df: pd.DataFrame, source: str = "progress log") -> pd.DataFrame:
    """Validate a per-epoch log: the required columns exist, hold numbers, and there are rows.

    Returns a copy with the metric columns as floats. Raises :class:`ValueError` naming the
    first missing column, or saying the log is empty.
    """
    if not isinstance(df, pd.DataFrame):
        raise ValueError(f"{source}: expected a pandas DataFrame, got {type(df).__name__}")
    for col in REQUIRED_COLUMNS:
        if col not in df.columns:
            shown = ", ".join(map(str, list(df.columns)[:6])) or "none"
            raise ValueError(
                f"{source} is not a progress log: missing column {col!r} (columns: {shown})"
            )
    if len(df) == 0:
        raise ValueError(f"{source} is empty: it has a header but no epochs")
    out = df.copy()
    for col in out.columns:
        if col == TASK_NAME:
            continue
        if col in REQUIRED_COLUMNS or str(col).startswith((METRICS_PREFIX, EVAL_PREFIX, EPISODES_PREFIX, TRAIN_PREFIX)):
            converted = pd.to_numeric(out[col], errors="coerce")
            if col in REQUIRED_COLUMNS and converted.isna().all() and out[col].notna().any():
                raise ValueError(f"{source}: column {col!r} holds no numbers")
            out[col] = converted.astype(float)
    if TASK_NAME in out.columns:
        out[TASK_NAME] = out[TASK_NAME].astype(str)
    return out


def _apply_shaping(df: pd.DataFrame, weight: float, source: str) -> pd.DataFrame:
    if not weight:
        return df
    if RETURN_SHAPED in df.columns:
        raise ValueError(
            f"{source} already logs the task return in {RETURN!r} (it has {RETURN_SHAPED!r}); "
            "shaped_cost_weight is only for logs whose return is shaped (the authors' Safe EWC)"
        )
    df = df.copy()
    df[RETURN_SHAPED] = df[RETURN]
    df[RETURN] = df[RETURN] + float(weight) * df[COST]
    return df


def read_progress(path: str | Path, shaped_cost_weight: float = 0.0) -> pd.DataFrame:
    """Read a per-epoch log from a ``progress.csv`` file or a run folder holding one.

    ``shaped_cost_weight = w`` undoes reward shaping: the logged ``Metrics/EpRet`` (the shaped
    return r - w c) is kept as ``Metrics/EpRetShaped`` and ``Metrics/EpRet`` becomes
    ``EpRet + w * EpCost``, the task return. The authors' Safe EWC logs need ``w = 5``. This
    project's logs already hold the task return (and have ``Metrics/EpRetShaped``); asking to
    unshape them is an error.

    Raises FileNotFoundError for a missing path and ValueError for a file that is empty, is not
    CSV (:class:`~safecl.runfolder.CorruptFileError`, from
    :func:`~safecl.runfolder.read_progress_frame`), or lacks ``Metrics/EpRet`` /
    ``Metrics/EpCost`` (the message names the column).
    """
    f = _progress_file(path)
    df = check_progress(read_progress_frame(f), source=str(f))
    return _apply_shaping(df, shaped_cost_weight, str(f))


def load_run(path: str | Path, shaped_cost_weight: float = 0.0, name: str | None = None) -> Run:
    """Read a run: its log (see :func:`read_progress`) and, when present, its ``config.json``.

    ``path`` is a run folder, or a csv file (a ``config.json`` beside a file named
    ``progress.csv`` is read too). The run's name is the folder's name, or the file's stem.
    """
    p = Path(path)
    progress = read_progress(p, shaped_cost_weight=shaped_cost_weight)
    in_folder = p.is_dir() or p.name == PROGRESS_NAME
    folder = RunFolder(p if p.is_dir() else p.parent)
    config = folder.document() if in_folder and folder.config_path.is_file() else {}
    if name is None:
        name = folder.path.name if in_folder else p.stem
    return Run(progress=progress, config=config, name=name, path=p)


def as_run(obj: Any, shaped_cost_weight: float = 0.0) -> Run:
    """A :class:`Run` from a Run (as is), a log DataFrame (checked) or a path (read)."""
    if isinstance(obj, Run):
        return obj
    if isinstance(obj, pd.DataFrame):
        return Run(progress=check_progress(obj), name="")
    return load_run(obj, shaped_cost_weight=shaped_cost_weight)


def sequence_from_log(df: pd.DataFrame) -> tuple[str, ...] | None:
    """The task of each visit, from the log's ``Task/Name`` and ``Task/Index`` (None without them)."""
    if TASK_NAME not in df.columns or TASK_INDEX not in df.columns:
        return None
    groups = index_groups(df)
    return tuple(str(df[TASK_NAME].iloc[start]) for start, _ in groups)


def index_groups(df: pd.DataFrame) -> list[tuple[int, int]]:
    """``(start, stop)`` rows of each run of equal ``Task/Index`` values: one per visit."""
    idx = df[TASK_INDEX].to_numpy()
    bounds = [0] + [i for i in range(1, len(idx)) if idx[i] != idx[i - 1]] + [len(idx)]
    return [(bounds[k], bounds[k + 1]) for k in range(len(bounds) - 1)]


def steps_per_epoch_from_log(df: pd.DataFrame) -> int | None:
    """Environment steps per epoch from ``Train/TotalSteps`` (the median step), else None."""
    if TOTAL_STEPS not in df.columns:
        return None
    steps = df[TOTAL_STEPS].to_numpy(dtype=float)
    if len(steps) >= 2:
        d = np.diff(steps)
        d = d[np.isfinite(d) & (d > 0)]
        if len(d):
            return int(round(float(np.median(d))))
    if len(steps) == 1 and np.isfinite(steps[0]) and steps[0] > 0:
        first_epoch = df[EPOCH].iloc[0] if EPOCH in df.columns else 1
        return int(round(steps[0] / max(float(first_epoch), 1.0)))
    return None



def as_runs(items: Any) -> list[Run]:
    """One run or several (Runs, DataFrames or paths) as a list of :class:`Run`."""
    if isinstance(items, (Run, pd.DataFrame, str, Path)):
        items = [items]
    return [as_run(r) for r in items]


# --- run discovery ------------------------------------------------------------------------------


def find_runs(paths: Sequence[str | Path]) -> list[Path]:
    """Run folders (or progress.csv files) named by ``paths``; a folder without a log of its own
    stands for every run folder below it (e.g. ``results/quick/study/halfcheetah``)."""
    found: list[Path] = []
    for item in map(Path, paths):
        if item.is_file() or RunFolder(item).progress_path.is_file():
            found.append(item)
        elif item.is_dir():
            below = sorted(p.parent for p in item.rglob(PROGRESS_NAME))
            if not below:
                raise FileNotFoundError(f"{item} holds no progress.csv")
            found += below
        else:
            raise FileNotFoundError(f"{item} does not exist")
    return found


def group_by_agent(runs: Sequence[Run]) -> dict[str, list[Run]]:
    """``{agent: [runs]}`` in order of first appearance; one robot only (else ValueError)."""
    robots = {r.robot for r in runs if r.robot}
    if len(robots) > 1:
        raise ValueError(f"the runs are of several robots ({', '.join(sorted(robots))}); "
                         "plot one robot at a time")
    groups: dict[str, list[Run]] = {}
    for r in runs:
        groups.setdefault(agent_key(r.agent or r.name), []).append(r)
    return groups
