"""The paper's per-task metrics, and a few more, from per-epoch training logs.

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

Per task (nominal, back, front) a log gives, under one of two conventions (see
:func:`task_metrics` for the formulas):

=================  ==================================================================  =======
key                metric                                                              better
=================  ==================================================================  =======
total_cost         Total Cost: cost summed over a visit's epochs, averaged over visits  lower
forget_pct         Task Forget Percentage, 100 (final - immediate) / |final|            lower
final_reward       Final Task Reward: return at the end of the task's last visit        higher
cost_forget        Cost Forget: rise of the episode cost on returning to the task       lower
forward_transfer   revisit's mean return minus the first visit's, epoch by epoch        higher
backward_transfer  return at the end of the run minus return at the end of 1st visit    higher
=================  ==================================================================  =======

Then :func:`aggregate` summarises seeds (mean, std with a stated ``ddof``, n, percentile bootstrap
95 % CI), :func:`tidy` makes the long table, and :func:`metrics_table` /
:func:`comparison_table` render the paper's tables to Markdown, HTML and LaTeX.
"""

from __future__ import annotations

import hashlib
import html
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from safecl import paper_numbers as _paper
from safecl.algorithms import ALGORITHMS
from safecl.study import PAPER_EPOCHS_PER_TASK, PAPER_SEQUENCE, TASKS
from safecl.columns import (
    COST,
    COST_SAFEPO,
    EP_LEN,
    EPISODES_COST,
    EPISODES_FINISHED,
    EPISODES_PREFIX,
    EPISODES_RETURN,
    EPOCH,
    EVAL_PREFIX,
    METRICS_PREFIX,
    RETURN,
    RETURN_SAFEPO,
    RETURN_SHAPED,
    SAFEPO_LEG_EVAL_RETURN,
    SAFEPO_NOMINAL_EVAL_RETURN,
    TASK_INDEX,
    TASK_NAME,
    TASK_VISIT,
    TOTAL_STEPS,
    TRAIN_PREFIX,
    WINDOW_PURE,
    eval_cost_column,
    eval_return_column,
)

# --- column names and constants -----------------------------------------------------------------
# The log's column names are defined in safecl.columns and stay importable from here (M.RETURN).

AUTHORS_COLUMN = {RETURN_SAFEPO: RETURN, COST_SAFEPO: COST}
"""Our column -> the authors' column holding the same quantity: their ``Metrics/EpRet`` is what
we log as ``Metrics/EpRetSafePO`` (the epoch's mean, over its episode ends, of the 20-episode
window; our ``Metrics/EpRet`` is that window at the epoch's end)."""

REQUIRED_COLUMNS = (RETURN, COST)
_EVAL_RE = re.compile(rf"^{re.escape(EVAL_PREFIX)}(?P<task>[^/]+)/(?P<what>EpRet|EpCost)$")

#: Episodes in the logged ``Metrics/Ep*`` moving window (SafePO's default, and ours).
WINDOW_EPISODES = 20

CONVENTIONS = ("paper", "clean", "clean-train")
PAPER_METRICS = _paper.PAPER_METRICS
EXTRA_METRICS = ("cost_forget", "forward_transfer", "backward_transfer")
METRICS = PAPER_METRICS + EXTRA_METRICS

METRIC_LABELS: Mapping[str, str] = MappingProxyType(
    {
        "total_cost": "Total Cost",
        "forget_pct": "Forget %",
        "final_reward": "Final Reward",
        "cost_forget": "Cost Forget",
        "forward_transfer": "Forward Transfer",
        "backward_transfer": "Backward Transfer",
    }
)
#: Which direction is better, per metric ("lower" or "higher").
METRIC_BETTER: Mapping[str, str] = MappingProxyType(
    {
        "total_cost": "lower",
        "forget_pct": "lower",
        "final_reward": "higher",
        "cost_forget": "lower",
        "forward_transfer": "higher",
        "backward_transfer": "higher",
    }
)

#: Display names of the agents, by key (:data:`safecl.algorithms.ALGORITHMS`).
AGENT_LABELS: Mapping[str, str] = MappingProxyType({a.name: a.label for a in ALGORITHMS.values()})
ROBOT_LABELS: Mapping[str, str] = MappingProxyType({"halfcheetah": "HalfCheetah", "ant": "Ant"})

TIDY_COLUMNS = ("agent", "robot", "task", "metric", "mean", "std", "n", "ci_low", "ci_high")


def agent_key(name: str) -> str:
    """Normalise an agent name: ``"PPO+EWC"``, ``"ppo_ewc"`` and ``"ppo-ewc"`` all give ``"ppo-ewc"``."""
    s = str(name).strip().lower()
    s = re.sub(r"[\s_+]+", "-", s)
    s = re.sub(r"-{2,}", "-", s).strip("-")
    return s


def agent_label(name: str) -> str:
    """Display name of an agent (``"safe-ewc"`` -> ``"Safe EWC"``); unknown names pass through."""
    return AGENT_LABELS.get(agent_key(name), str(name))


# --- reading logs -------------------------------------------------------------------------------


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
        return _sequence_from_log(self.progress)

    @property
    def steps_per_epoch(self) -> int | None:
        """Environment steps per epoch, from the config or the log's ``Train/TotalSteps``."""
        spe = self.config.get("steps_per_epoch")
        if spe:
            return int(spe)
        return _steps_per_epoch_from_log(self.progress)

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
    def agent(self) -> str | None:
        algo = self.config.get("algo") or self.config.get("agent")
        return agent_key(algo) if algo else _infer_from_name(self.name)[0]

    @property
    def robot(self) -> str | None:
        robot = self.config.get("robot")
        return str(robot).lower() if robot else _infer_from_name(self.name)[1]

    @property
    def seed(self) -> int | None:
        if self.config.get("seed") is not None:
            return int(self.config["seed"])
        return _infer_from_name(self.name)[2]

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


def _infer_from_name(name: str) -> tuple[str | None, str | None, int | None]:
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
        f = p / "progress.csv"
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
    CSV, or lacks ``Metrics/EpRet`` / ``Metrics/EpCost`` (the message names the column).
    """
    f = _progress_file(path)
    try:
        df = pd.read_csv(f)
    except pd.errors.EmptyDataError:
        raise ValueError(f"{f} is empty: not a progress log") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ValueError(f"{f} is not a CSV progress log ({exc})") from None
    df = check_progress(df, source=str(f))
    return _apply_shaping(df, shaped_cost_weight, str(f))


def load_run(path: str | Path, shaped_cost_weight: float = 0.0, name: str | None = None) -> Run:
    """Read a run: its log (see :func:`read_progress`) and, when present, its ``config.json``.

    ``path`` is a run folder, or a csv file (a ``config.json`` beside a file named
    ``progress.csv`` is read too). The run's name is the folder's name, or the file's stem.
    """
    p = Path(path)
    progress = read_progress(p, shaped_cost_weight=shaped_cost_weight)
    cfg_path = p / "config.json" if p.is_dir() else p.parent / "config.json"
    config: dict = {}
    if cfg_path.is_file() and (p.is_dir() or p.name == "progress.csv"):
        try:
            config = json.loads(cfg_path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{cfg_path} is not valid JSON ({exc})") from None
        if not isinstance(config, dict):
            raise ValueError(f"{cfg_path} does not hold a JSON object")
    if name is None:
        name = p.name if p.is_dir() else (p.parent.name if p.name == "progress.csv" else p.stem)
    return Run(progress=progress, config=config, name=name, path=p)


def _as_run(obj: Any, shaped_cost_weight: float = 0.0) -> Run:
    if isinstance(obj, Run):
        return obj
    if isinstance(obj, pd.DataFrame):
        return Run(progress=check_progress(obj), name="")
    return load_run(obj, shaped_cost_weight=shaped_cost_weight)


def _sequence_from_log(df: pd.DataFrame) -> tuple[str, ...] | None:
    if TASK_NAME not in df.columns or TASK_INDEX not in df.columns:
        return None
    groups = _index_groups(df)
    return tuple(str(df[TASK_NAME].iloc[start]) for start, _ in groups)


def _index_groups(df: pd.DataFrame) -> list[tuple[int, int]]:
    idx = df[TASK_INDEX].to_numpy()
    bounds = [0] + [i for i in range(1, len(idx)) if idx[i] != idx[i - 1]] + [len(idx)]
    return [(bounds[k], bounds[k + 1]) for k in range(len(bounds) - 1)]


def _steps_per_epoch_from_log(df: pd.DataFrame) -> int | None:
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


def known_tasks(progress: pd.DataFrame) -> tuple[str, ...]:
    """Tasks a sequence may name: nominal, back, front, and any task the log itself names."""
    names = list(TASKS)
    if TASK_NAME in progress.columns:
        names += [str(t) for t in pd.unique(progress[TASK_NAME])]
    for col in progress.columns:
        m = _EVAL_RE.match(str(col))
        if m:
            names.append(m.group("task"))
    return tuple(dict.fromkeys(names))


# --- task layout --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Visit:
    """One stretch of the sequence: ``task`` trained on rows ``start:stop`` of the log."""

    task: str
    start: int
    stop: int
    position: int  # index in the sequence
    number: int  # 0-based visit count of this task

    @property
    def last(self) -> int:
        return self.stop - 1


def parse_sequence(sequence: str | Sequence[str]) -> tuple[str, ...]:
    """``"nominal,back"`` or ``["nominal", "back"]`` -> ``("nominal", "back")``."""
    if isinstance(sequence, str):
        items = [s.strip() for s in sequence.split(",")]
    else:
        items = [str(s).strip() for s in sequence]
    items = [s for s in items if s]
    if not items:
        raise ValueError("the task sequence is empty")
    return tuple(items)


def task_layout(
    progress: pd.DataFrame,
    sequence: str | Sequence[str] | None = None,
    epochs_per_task: int | None = None,
) -> list[Visit]:
    """Split a log into task visits.

    ``sequence`` defaults to the log's own ``Task/Name`` / ``Task/Index`` columns, else the
    paper's sequence; ``epochs_per_task`` defaults to the visit lengths of the log's
    ``Task/Index`` column, else 50. Each entry of the sequence is one visit of ``E`` epochs; rows
    after the last visit are ignored. Raises ValueError for an unknown task, a non-positive
    ``epochs_per_task``, too few epochs, or a log whose ``Task/Name`` disagrees with the sequence.
    """
    has_index = TASK_INDEX in progress.columns and progress[TASK_INDEX].notna().all()
    seq = parse_sequence(sequence) if sequence is not None else (
        _sequence_from_log(progress) if has_index and TASK_NAME in progress.columns else PAPER_SEQUENCE
    )
    valid = known_tasks(progress)
    for t in seq:
        if t not in valid:
            raise ValueError(f"unknown task {t!r} in the sequence; valid tasks: {', '.join(valid)}")
    if epochs_per_task is None and has_index:
        bounds = _index_groups(progress)
        if len(bounds) < len(seq):
            raise ValueError(
                f"too few epochs: the log covers {len(bounds)} task visits but the sequence has "
                f"{len(seq)} ({', '.join(seq)})"
            )
        bounds = bounds[: len(seq)]
    else:
        E = PAPER_EPOCHS_PER_TASK if epochs_per_task is None else epochs_per_task
        if isinstance(E, bool) or int(E) != E or E < 1:
            raise ValueError(f"epochs_per_task must be a positive integer, got {epochs_per_task!r}")
        E = int(E)
        need = E * len(seq)
        if len(progress) < need:
            raise ValueError(
                f"too few epochs: the log has {len(progress)} but a sequence of {len(seq)} tasks "
                f"x {E} epochs per task needs {need}"
            )
        bounds = [(k * E, (k + 1) * E) for k in range(len(seq))]
    counts: dict[str, int] = {}
    visits = []
    for pos, (task, (start, stop)) in enumerate(zip(seq, bounds)):
        visits.append(Visit(task, start, stop, pos, counts.get(task, 0)))
        counts[task] = counts.get(task, 0) + 1
    if TASK_NAME in progress.columns:
        names = progress[TASK_NAME].to_numpy()
        for v in visits:
            bad = [i for i in range(v.start, v.stop) if names[i] != v.task]
            if bad:
                raise ValueError(
                    f"the log's {TASK_NAME} is {names[bad[0]]!r} at epoch row {bad[0]}, but the "
                    f"sequence puts {v.task!r} there (visit {v.position})"
                )
    return visits


def _ordered_tasks(visits: Iterable[Visit]) -> list[str]:
    seen = list(dict.fromkeys(v.task for v in visits))
    return [t for t in TASKS if t in seen] + [t for t in seen if t not in TASKS]


# --- the metrics --------------------------------------------------------------------------------


def _nanmean(values: Iterable[float]) -> float:
    arr = np.asarray(list(values), dtype=float)
    arr = arr[~np.isnan(arr)]
    return float(arr.mean()) if len(arr) else math.nan


def _rel_drop(final: float, immediate: float) -> float:
    if math.isnan(final) or math.isnan(immediate):
        return math.nan
    if final == 0:
        return math.nan if immediate == 0 else math.copysign(math.inf, -immediate)
    return (final - immediate) / abs(final)


def _pure_mask(df: pd.DataFrame, visits: list[Visit], steps_per_epoch: int | None, window: int) -> np.ndarray:
    """Per row: does the logged moving window hold only episodes of the current visit?

    From ``Metrics/WindowPure`` when logged. Otherwise estimated: the first visit of the run is
    pure throughout; in a later visit the first ``ceil(window * L / S)`` epochs are not, where
    ``L`` is the episode length (``Metrics/EpLen``, the larger of its values at the end of the
    previous visit and the first epoch of this one) and ``S`` the steps per epoch. ``ceil(WL/S)``
    epochs finish ``window`` episodes; one epoch more is allowed for the episodes that straddle
    the switch in the SafePO logs (their environments were not reset at a task change), which
    holds as long as every environment finishes at least one episode per epoch.
    """
    n = len(df)
    if WINDOW_PURE in df.columns and df[WINDOW_PURE].notna().any():
        return df[WINDOW_PURE].fillna(0).to_numpy(dtype=float) >= 0.5
    if EP_LEN not in df.columns or not steps_per_epoch:
        missing = EP_LEN if EP_LEN not in df.columns else TOTAL_STEPS
        raise ValueError(
            f"the clean convention needs {WINDOW_PURE!r}, or {EP_LEN!r} and {TOTAL_STEPS!r} to "
            f"estimate it; the log lacks {missing!r} (use convention='paper')"
        )
    ep_len = df[EP_LEN].to_numpy(dtype=float)
    pure = np.ones(n, dtype=bool)
    for prev, v in zip(visits[:-1], visits[1:]):
        lens = [x for x in (ep_len[prev.last], ep_len[v.start]) if np.isfinite(x) and x > 0]
        length = max(lens) if lens else float(steps_per_epoch)
        skip = math.ceil(window * length / steps_per_epoch)
        pure[v.start : min(v.start + skip, v.stop)] = False
    return pure


def _paper_task(ret: np.ndarray, cost: np.ndarray, visits: list[Visit]) -> dict[str, float]:
    lengths = {v.stop - v.start for v in visits}
    if len(lengths) != 1:
        raise ValueError("the paper convention needs visits of equal length (epochs_per_task)")
    E = lengths.pop()
    n = len(visits)
    R = np.concatenate([ret[v.start : v.stop] for v in visits])
    C = np.concatenate([cost[v.start : v.stop] for v in visits])
    if (E + 1) * (n - 1) >= len(R):
        raise ValueError(
            f"the paper convention's row (E+1)*(i+1) runs past the log for E = {E} epochs per "
            f"task and {n} visits; use convention='clean'"
        )
    total_cost = float(np.mean([C[j * E : (j + 1) * E].sum() for j in range(n)]))
    finals = [R[(E - 1) * (i + 1)] for i in range(n - 1)]
    imms = [R[(E + 1) * (i + 1)] for i in range(n - 1)]
    cfinals = [C[(E - 1) * (i + 1)] for i in range(n - 1)]
    cimms = [C[(E + 1) * (i + 1)] for i in range(n - 1)]
    final_reward = float(R[(E - 1) * n])
    first = R[:E]
    return {
        "total_cost": total_cost,
        "forget_pct": 100.0 * _nanmean(_rel_drop(f, i) for f, i in zip(finals, imms)),
        "final_reward": final_reward,
        "cost_forget": _nanmean(i - f for f, i in zip(cfinals, cimms)),
        "forward_transfer": _nanmean(
            float(np.mean(R[j * E : (j + 1) * E] - first)) for j in range(1, n)
        ),
        "backward_transfer": final_reward - float(R[E - 1]) if n > 1 else math.nan,
    }


def _auc_difference(series: np.ndarray, first: Visit, other: Visit) -> float:
    m = min(first.stop - first.start, other.stop - other.start)
    a = series[first.start : first.start + m]
    b = series[other.start : other.start + m]
    ok = np.isfinite(a) & np.isfinite(b)
    return float(np.mean(b[ok] - a[ok])) if ok.any() else math.nan


def _last_finite(series: np.ndarray, lo: int, hi: int) -> float:
    """The last finite value of ``series[lo:hi]`` (NaN when none)."""
    for i in range(hi - 1, lo - 1, -1):
        if 0 <= i < len(series) and np.isfinite(series[i]):
            return float(series[i])
    return math.nan


def _clean_task(
    df: pd.DataFrame, visits: list[Visit], all_visits: list[Visit], pure: np.ndarray, use_eval: bool
) -> dict[str, float]:
    task = visits[0].task
    ret = df[RETURN].to_numpy(dtype=float)
    cost = df[COST].to_numpy(dtype=float)
    pure_ret = np.where(pure, ret, np.nan)
    pure_cost = np.where(pure, cost, np.nan)

    # Total Cost: per visit, (epochs in the visit) x (mean per-epoch episode cost), averaged.
    if EPISODES_COST in df.columns:
        epoch_cost = df[EPISODES_COST].to_numpy(dtype=float)
    else:
        epoch_cost = pure_cost
    per_visit = []
    for v in visits:
        seg = epoch_cost[v.start : v.stop]
        per_visit.append((v.stop - v.start) * _nanmean(seg))
    total_cost = _nanmean(per_visit)

    if use_eval:
        eret = df[eval_return_column(task)].to_numpy(dtype=float)
        ecol = eval_cost_column(task)
        ecost = df[ecol].to_numpy(dtype=float) if ecol in df.columns else None
        finals = [_last_finite(eret, v.start, v.stop) for v in visits]
        # immediate: the latest evaluation after the previous visit ended and before the revisit
        imms = [
            _last_finite(eret, prev.stop, v.start) for prev, v in zip(visits[:-1], visits[1:])
        ]
        if ecost is not None:
            cfin = [_last_finite(ecost, v.start, v.stop) for v in visits[:-1]]
            cimm = [_last_finite(ecost, p.stop, v.start) for p, v in zip(visits[:-1], visits[1:])]
        else:
            cfin = [pure_cost[v.last] for v in visits[:-1]]
            cimm = [_first_finite(pure_cost, v.start, v.stop) for v in visits[1:]]
        auc_series = eret
        end_of_run = _last_finite(eret, 0, all_visits[-1].stop)
        bwt = end_of_run - finals[0]
    else:
        finals = [pure_ret[v.last] for v in visits]
        imms = [_first_finite(pure_ret, v.start, v.stop) for v in visits[1:]]
        cfin = [pure_cost[v.last] for v in visits[:-1]]
        cimm = [_first_finite(pure_cost, v.start, v.stop) for v in visits[1:]]
        auc_series = df[EPISODES_RETURN].to_numpy(dtype=float) if EPISODES_RETURN in df.columns else pure_ret
        bwt = finals[-1] - finals[0] if len(visits) > 1 else math.nan
    return {
        "total_cost": total_cost,
        "forget_pct": 100.0 * _nanmean(_rel_drop(f, i) for f, i in zip(finals[:-1], imms)),
        "final_reward": float(finals[-1]),
        "cost_forget": _nanmean(i - f for f, i in zip(cfin, cimm)),
        "forward_transfer": _nanmean(_auc_difference(auc_series, visits[0], v) for v in visits[1:]),
        "backward_transfer": float(bwt),
    }


def _first_finite(series: np.ndarray, lo: int, hi: int) -> float:
    for i in range(lo, hi):
        if np.isfinite(series[i]):
            return float(series[i])
    return math.nan


def _has_values(df: pd.DataFrame, *columns: str) -> bool:
    return all(c in df.columns and df[c].notna().all() for c in columns)


def _has_eval(df: pd.DataFrame, task: str, rows: int) -> bool:
    col = eval_return_column(task)
    return col in df.columns and bool(np.isfinite(df[col].to_numpy(dtype=float)[:rows]).any())


def task_metrics(
    progress: pd.DataFrame | Run | str | Path,
    sequence: str | Sequence[str] | None = None,
    epochs_per_task: int | None = None,
    convention: str = "clean",
    *,
    steps_per_epoch: int | None = None,
    window: int = WINDOW_EPISODES,
) -> dict[str, dict[str, float]]:
    """Per-task metrics of one run: ``{task: {metric: value}}``, tasks in the order nominal, back, front.

    ``progress`` is a log (DataFrame), a :class:`Run`, or a path (file or run folder). For a run
    with a ``config.json``, ``sequence`` and ``epochs_per_task`` default to its schedule; for a log
    with Task columns, to those; otherwise to the paper's sequence and 50 epochs per task. Each
    entry of the sequence is one visit. Notation: task k has visits v = 0..n-1; ``r_t`` and
    ``c_t`` are the logged ``Metrics/EpRet`` and ``Metrics/EpCost`` at epoch row t.

    ``convention="paper"`` -- the published analysis, row for row (reproduces Tables I and II).
    ``r`` and ``c`` are then ``Metrics/EpRetSafePO`` and ``Metrics/EpCostSafePO`` where the log
    has them (what the authors logged as EpRet/EpCost, :data:`AUTHORS_COLUMN`). Concatenate task k's rows over its visits into R and C (E rows per visit, n visits):

    - Total Cost = (1/n) sum_v sum_{j=vE}^{(v+1)E-1} C_j
    - final_i = R[(E-1)(i+1)], immediate_i = R[(E+1)(i+1)], i = 0..n-2 (these rows drift from
      the visit boundaries for later visits: row 98, not 99, for the second visit's end)
    - Forget % = 100 * mean_i (final_i - immediate_i) / |final_i|
    - Final Reward = R[(E-1)n]
    - Cost Forget = mean_i (C[(E+1)(i+1)] - C[(E-1)(i+1)])

    ``convention="clean-train"`` -- visit-aligned, from the training log. An epoch is *pure* when
    its 20-episode window holds only episodes of the current visit (``Metrics/WindowPure == 1``;
    without that column estimated from ``Metrics/EpLen`` and the steps per epoch, see
    ``_pure_mask``). With ``a_v`` the first pure epoch and ``b_v`` the last epoch of visit v:

    - final_v = r[b_v] (NaN if not pure), immediate_v = r[a_v], for revisits v = 1..n-1
    - Forget % = 100 * mean_{v>=1} (final_{v-1} - immediate_v) / |final_{v-1}|
    - Final Reward = r[b_{n-1}]
    - Cost Forget = mean_{v>=1} (c[a_v] - c[b_{v-1}])
    - Total Cost = (1/n) sum_v E_v * mean_{t in v} e_t, where e_t is ``Episodes/EpCost`` (the mean
      cost of the episodes finished in epoch t) when logged, else c_t over pure epochs; with every
      epoch present this is the plain sum over the visit. The first, impure epochs of a visit are
      thus charged at the visit's mean cost instead of the previous task's.

    ``convention="clean"`` (the default for this project's runs) -- as ``clean-train``, but for a
    task with evaluation columns ``Eval/<task>/EpRet`` the return numbers come from evaluation,
    which measures the policy on task k whatever task is being trained:

    - final_v = eval of k at the last epoch of visit v (the last evaluation within the visit)
    - immediate_v = eval of k at the epoch just before visit v starts, i.e. at the end of the
      intervening tasks (the latest evaluation between visits v-1 and v), so forgetting is the
      drop of performance on k between leaving it and coming back, before any retraining
    - Final Reward = final_{n-1}; Cost Forget likewise from ``Eval/<task>/EpCost`` when logged
    - Total Cost stays the training cost (the cost paid while learning).
    Tasks without evaluation columns fall back to ``clean-train``.

    Beyond the paper (all conventions, same final/immediate epochs as above):

    - ``cost_forget``: mean over revisits of (immediate cost - final cost), in cost units per
      episode; the safety analogue of forgetting (positive: the agent is less safe on returning).
    - ``forward_transfer``: a single-run version of Wolczyk et al. (2021, Continual World): the
      normalised area under the return curve of a revisit minus that of the task's first visit,
      i.e. mean over revisits v of mean_j (x_{v,j} - x_{0,j}) over epoch offsets j where both are
      available, in return units. x is ``Eval/<task>/EpRet`` (clean, with eval), else
      ``Episodes/EpRet`` when logged, else r over pure epochs; all epochs of R for ``paper``.
      The task's first visit plays the role of the reference learner; positive means the agent
      learns the task faster/better when it comes back.
    - ``backward_transfer``: Lopez-Paz & Ranzato (2017), as in Khetarpal et al. (2022):
      BWT_k = R_k(end of run) - R_k(end of k's first visit). With evaluation columns R_k(end of
      run) is the last evaluation of k in the run; from training logs only it is the return at
      the end of k's last visit, so the number is the net change between the first and the last
      visit (re-learning included); NaN for a task visited once without evaluation.

    NaN marks a number a log cannot give (a task visited once has no forgetting).
    """
    if convention not in CONVENTIONS:
        raise ValueError(f"unknown convention {convention!r}; choose one of {', '.join(CONVENTIONS)}")
    run = _as_run(progress)
    df = run.progress
    if sequence is None and run.config:
        sequence = run.sequence
    if epochs_per_task is None and run.config:
        epochs_per_task = run.epochs_per_task
    visits = task_layout(df, sequence, epochs_per_task)
    if window < 1:
        raise ValueError(f"window must be a positive number of episodes, got {window}")
    tasks = _ordered_tasks(visits)
    out: dict[str, dict[str, float]] = {}
    if convention == "paper":
        # The published analysis read the authors' Metrics/EpRet, which is our EpRetSafePO.
        ret_col, cost_col = ((RETURN_SAFEPO, COST_SAFEPO) if _has_values(df, RETURN_SAFEPO, COST_SAFEPO)
                             else (RETURN, COST))
        ret = df[ret_col].to_numpy(dtype=float)
        cost = df[cost_col].to_numpy(dtype=float)
        for t in tasks:
            out[t] = _paper_task(ret, cost, [v for v in visits if v.task == t])
        return out
    spe = steps_per_epoch or (run.steps_per_epoch if run.config else None) or _steps_per_epoch_from_log(df)
    pure = _pure_mask(df, visits, spe, window)
    rows = visits[-1].stop
    for t in tasks:
        mine = [v for v in visits if v.task == t]
        use_eval = convention == "clean" and _has_eval(df, t, rows)
        out[t] = _clean_task(df, mine, visits, pure, use_eval)
    return out


# --- aggregation over seeds ---------------------------------------------------------------------


def bootstrap_ci(
    values: Sequence[float], confidence: float = 0.95, n_boot: int = 10_000, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of the mean.

    Draws ``n_boot`` resamples (with replacement, same size) from a fixed-seed generator and
    returns the ``(1-confidence)/2`` and ``(1+confidence)/2`` quantiles of their means. With one
    value the interval is degenerate: ``(x, x)``; with none, ``(nan, nan)``.
    """
    x = np.asarray(values, dtype=float)
    if len(x) == 0:
        return math.nan, math.nan
    if len(x) == 1 or np.all(x == x[0]):
        return float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(n_boot, len(x)))
    means = x[idx].mean(axis=1)
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def summarize(
    values: Sequence[float], ddof: int = 0, confidence: float = 0.95, n_boot: int = 10_000, seed: int = 0
) -> dict[str, float]:
    """``{"mean", "std", "n", "ci_low", "ci_high"}`` of the finite values (NaN ones are dropped).

    ``std`` uses ``ddof`` (0: population std, as the published analysis; 1: sample std, NaN for
    one value).
    """
    x = np.asarray(list(values), dtype=float)
    x = x[np.isfinite(x)]
    n = len(x)
    mean = float(x.mean()) if n else math.nan
    std = float(x.std(ddof=ddof)) if n > ddof else math.nan
    lo, hi = bootstrap_ci(x, confidence, n_boot, seed)
    return {"mean": mean, "std": std, "n": n, "ci_low": lo, "ci_high": hi}


def aggregate(
    results: Sequence[Mapping[str, Mapping[str, float]]],
    ddof: int = 0,
    *,
    confidence: float = 0.95,
    n_boot: int = 10_000,
    seed: int = 0,
) -> dict[str, dict[str, dict[str, float]]]:
    """Summarise per-seed :func:`task_metrics` results: ``{task: {metric: summary}}``.

    Each summary is :func:`summarize`'s ``{"mean", "std", "n", "ci_low", "ci_high"}``: mean, std
    with ``ddof`` (default 0, the published analysis's population std), the number of seeds with
    a finite value, and a percentile bootstrap CI of the mean (``n_boot`` resamples, generator
    seeded with ``seed`` for every cell, so results do not depend on the order of cells).
    """
    if not results:
        raise ValueError("aggregate needs at least one per-seed result")
    tasks = list(dict.fromkeys(t for r in results for t in r))
    out: dict[str, dict[str, dict[str, float]]] = {}
    for t in tasks:
        metrics = list(dict.fromkeys(m for r in results for m in r.get(t, {})))
        out[t] = {
            m: summarize(
                [r.get(t, {}).get(m, math.nan) for r in results], ddof, confidence, n_boot, seed
            )
            for m in metrics
        }
    return out


def evaluate_runs(
    runs: Sequence[Run | pd.DataFrame | str | Path],
    sequence: str | Sequence[str] | None = None,
    epochs_per_task: int | None = None,
    convention: str = "clean",
    *,
    shaped_cost_weight: float = 0.0,
    ddof: int = 0,
    **aggregate_kwargs: Any,
) -> dict[str, dict[str, dict[str, float]]]:
    """:func:`task_metrics` of each seed's run, then :func:`aggregate` over the seeds."""
    per_seed = [
        task_metrics(_as_run(r, shaped_cost_weight), sequence, epochs_per_task, convention)
        for r in runs
    ]
    return aggregate(per_seed, ddof=ddof, **aggregate_kwargs)


def tidy(
    aggregated: Mapping[Any, Mapping[str, Mapping[str, Mapping[str, float]]]],
    robot: str | None = None,
) -> pd.DataFrame:
    """Long table of aggregated results, one row per (agent, robot, task, metric).

    ``aggregated`` maps an agent (or an ``(agent, robot)`` pair) to :func:`aggregate`'s output.
    Columns: agent, robot, task, metric, mean, std, n, ci_low, ci_high.
    """
    rows = []
    for key, agg in aggregated.items():
        agent, rob = key if isinstance(key, tuple) else (key, robot)
        for task, by_metric in agg.items():
            for metric, s in by_metric.items():
                rows.append(
                    {
                        "agent": agent_key(agent),
                        "robot": rob,
                        "task": task,
                        "metric": metric,
                        "mean": s["mean"],
                        "std": s["std"],
                        "n": int(s["n"]),
                        "ci_low": s.get("ci_low", math.nan),
                        "ci_high": s.get("ci_high", math.nan),
                    }
                )
    return pd.DataFrame(rows, columns=list(TIDY_COLUMNS))


# --- the published logs -------------------------------------------------------------------------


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
            run.config = {"robot": robot, "algo": agent, "seed": _infer_from_name(run.name)[2]}
            runs.append(run)
        out[agent] = runs
    return out


def published_metrics(
    reference_dir: str | Path,
    robots: Sequence[str] = _paper.PAPER_ROBOTS,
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


# --- tables -------------------------------------------------------------------------------------


def _fmt(x: float, decimals: int) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return f"{x:.{decimals}f}"


def _metric_heading(metric: str) -> str:
    label = METRIC_LABELS.get(metric, metric)
    better = METRIC_BETTER.get(metric)
    if better is None:
        return label
    return f"{label} {'↓' if better == 'lower' else '↑'}"


@dataclass
class Table:
    """A table in the paper's layout: metric blocks of agent rows, one column per task.

    ``rows[i]`` are the cells of row i after the two label columns; ``bold[i][j]`` marks cells to
    emphasise; ``groups[i]`` is the block (metric) label of row i and ``labels[i]`` its agent.
    Render with :meth:`to_markdown`, :meth:`to_html`, :meth:`to_latex` or :meth:`to_text`; in
    Jupyter it shows as HTML.
    """

    columns: list[str]
    groups: list[str]
    labels: list[str]
    rows: list[list[str]]
    bold: list[list[bool]]
    group_title: str = "Metric"
    label_title: str = "Agent"
    caption: str | None = None
    notes: list[str] = field(default_factory=list)
    column_groups: list[tuple[str, int]] | None = None  # (heading, span) over the cell columns

    def _block_starts(self) -> list[bool]:
        return [i == 0 or self.groups[i] != self.groups[i - 1] for i in range(len(self.groups))]

    def to_markdown(self) -> str:
        """A pipe table (GitHub / MyST Markdown), best cells in ``**bold**``."""
        cols = self.columns
        if self.column_groups:
            cols = []
            it = iter(self.columns)
            for head, span in self.column_groups:
                cols += [f"{head} {next(it)}" for _ in range(span)]
        head = [self.group_title, self.label_title] + cols
        lines = []
        if self.caption:
            lines += [f"**{self.caption}**", ""]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "|".join([":---", ":---"] + ["---:"] * len(cols)) + "|")
        for start, g, lab, cells, b in zip(self._block_starts(), self.groups, self.labels, self.rows, self.bold):
            shown = [f"**{c}**" if bb else c for c, bb in zip(cells, b)]
            lines.append("| " + " | ".join([g if start else "", lab] + shown) + " |")
        for note in self.notes:
            lines += ["", note]
        return "\n".join(lines) + "\n"

    def to_html(self) -> str:
        """A standalone ``<table>`` (metric cells span their block; best cells in ``<strong>``)."""
        e = html.escape
        out = ['<table class="safecl-table" style="border-collapse:collapse">']
        if self.caption:
            out.append(f"<caption>{e(self.caption)}</caption>")
        out.append("<thead>")
        if self.column_groups:
            out.append("<tr><th></th><th></th>" + "".join(
                f'<th colspan="{span}" style="text-align:center">{e(h)}</th>'
                for h, span in self.column_groups) + "</tr>")
        out.append(
            "<tr>"
            + f'<th style="text-align:left">{e(self.group_title)}</th>'
            + f'<th style="text-align:left">{e(self.label_title)}</th>'
            + "".join(f'<th style="text-align:right">{e(c)}</th>' for c in self.columns)
            + "</tr></thead><tbody>"
        )
        starts = self._block_starts()
        spans = []
        for i, s in enumerate(starts):
            if s:
                j = i + 1
                while j < len(starts) and not starts[j]:
                    j += 1
                spans.append(j - i)
            else:
                spans.append(0)
        for i, (g, lab, cells, b) in enumerate(zip(self.groups, self.labels, self.rows, self.bold)):
            border = "border-top:2px solid #888;" if starts[i] and i else ""
            tr = f'<tr style="{border}">' if border else "<tr>"
            if starts[i]:
                tr += (f'<th rowspan="{spans[i]}" style="text-align:left;vertical-align:top">'
                       f"{e(g)}</th>")
            tr += f'<td style="text-align:left">{e(lab)}</td>'
            for c, bb in zip(cells, b):
                c = e(c)
                tr += f'<td style="text-align:right">{"<strong>" + c + "</strong>" if bb else c}</td>'
            out.append(tr + "</tr>")
        out.append("</tbody></table>")
        for note in self.notes:
            out.append(f'<p style="font-size:smaller">{e(note)}</p>')
        return "\n".join(out) + "\n"

    def to_latex(self, label: str | None = None) -> str:
        """A ``booktabs`` table (``\\usepackage{booktabs}``), best cells in ``\\textbf``."""

        def tex(s: str) -> str:
            s = s.replace("\\", r"\textbackslash{}")
            for a, b in (("&", r"\&"), ("%", r"\%"), ("#", r"\#"), ("_", r"\_")):
                s = s.replace(a, b)
            return s.replace(" ± ", r" $\pm$ ").replace("↓", r"$\downarrow$").replace(
                "↑", r"$\uparrow$").replace("Δ", r"$\Delta$").replace("σ", r"$\sigma$").replace(
                "†", r"$^\dagger$")

        ncell = len(self.columns)
        lines = [r"\begin{table}[t]", r"\centering"]
        if self.caption:
            lines.append(rf"\caption{{{tex(self.caption)}}}")
        if label:
            lines.append(rf"\label{{{label}}}")
        lines.append(r"\begin{tabular}{ll" + "r" * ncell + "}")
        lines.append(r"\toprule")
        if self.column_groups:
            heads, rules, col = [], [], 3
            for h, span in self.column_groups:
                heads.append(rf"\multicolumn{{{span}}}{{c}}{{{tex(h)}}}")
                rules.append(rf"\cmidrule(lr){{{col}-{col + span - 1}}}")
                col += span
            lines.append(" & & " + " & ".join(heads) + r" \\")
            lines.append(" ".join(rules))
        lines.append(" & ".join([tex(self.group_title), tex(self.label_title)]
                                + [tex(c) for c in self.columns]) + r" \\")
        lines.append(r"\midrule")
        for i, (start, g, lab, cells, b) in enumerate(
            zip(self._block_starts(), self.groups, self.labels, self.rows, self.bold)
        ):
            if start and i:
                lines.append(r"\midrule")
            shown = [rf"\textbf{{{tex(c)}}}" if bb else tex(c) for c, bb in zip(cells, b)]
            lines.append(" & ".join([tex(g) if start else "", tex(lab)] + shown) + r" \\")
        lines.append(r"\bottomrule")
        lines.append(r"\end{tabular}")
        for note in self.notes:
            lines.append(rf"\par\smallskip{{\footnotesize {tex(note)}}}")
        lines.append(r"\end{table}")
        return "\n".join(lines) + "\n"

    def to_text(self) -> str:
        """Plain aligned text for a terminal; best cells marked with ``*``."""
        head = [self.group_title, self.label_title] + list(self.columns)
        body = []
        for start, g, lab, cells, b in zip(self._block_starts(), self.groups, self.labels, self.rows, self.bold):
            body.append([g if start else "", lab] + [c + ("*" if bb else " ") for c, bb in zip(cells, b)])
        widths = [max(len(r[k]) for r in [head] + body) for k in range(len(head))]
        def line(r):
            return "  ".join(c.ljust(w) if k < 2 else c.rjust(w) for k, (c, w) in enumerate(zip(r, widths))).rstrip()
        out = []
        if self.caption:
            out.append(self.caption)
        out.append(line(head))
        out.append("-" * len(line(head)))
        out += [line(r) for r in body]
        if any(any(b) for b in self.bold):
            out.append("* best in its column")
        out += self.notes
        return "\n".join(out) + "\n"

    def to(self, fmt: str) -> str:
        """Render as ``"markdown"``, ``"html"``, ``"latex"`` or ``"text"`` (``"table"``)."""
        fmts = {"markdown": self.to_markdown, "html": self.to_html, "latex": self.to_latex,
                "text": self.to_text, "table": self.to_text}
        if fmt not in fmts:
            raise ValueError(f"unknown table format {fmt!r}; choose one of {', '.join(fmts)}")
        return fmts[fmt]()

    def _repr_html_(self) -> str:
        return self.to_html()

    def __str__(self) -> str:
        return self.to_text()


def _select(df: pd.DataFrame, robot: str | None) -> pd.DataFrame:
    missing = [c for c in ("agent", "task", "metric", "mean", "std") if c not in df.columns]
    if missing:
        raise ValueError(f"not a tidy metrics table: missing column {missing[0]!r}")
    if robot is not None:
        df = df[df["robot"] == robot]
        if df.empty:
            raise ValueError(f"no rows for robot {robot!r}")
    elif "robot" in df.columns and df["robot"].nunique(dropna=True) > 1:
        raise ValueError("the table holds several robots; pass robot=...")
    return df


def metrics_table(
    frame: pd.DataFrame,
    robot: str | None = None,
    metrics: Sequence[str] = PAPER_METRICS,
    tasks: Sequence[str] | None = None,
    agents: Sequence[str] | None = None,
    decimals: int = 1,
    bold_best: bool = True,
    caption: str | None = None,
    show_ci: bool = False,
) -> Table:
    """The paper's table from a :func:`tidy` frame: rows agent, columns task, a block per metric.

    Cells read ``mean ± std``, with ``show_ci`` followed by the bootstrap confidence interval
    of the mean, ``[ci_low, ci_high]``; the best mean of each column within a metric block is
    bold (lowest Total Cost and Forget %, highest Final Reward).
    """
    df = _select(frame, robot)
    tasks = list(tasks) if tasks is not None else [t for t in TASKS if t in set(df["task"])] + [
        t for t in dict.fromkeys(df["task"]) if t not in TASKS]
    agents = list(agents) if agents is not None else list(dict.fromkeys(df["agent"]))
    metrics = [m for m in metrics if m in set(df["metric"])]
    cell = {(r.agent, r.task, r.metric): (r.mean, r.std) for r in df.itertuples()}
    interval = {(r.agent, r.task, r.metric): (getattr(r, "ci_low", math.nan), getattr(r, "ci_high", math.nan))
                for r in df.itertuples()}
    groups, labels, rows, bold = [], [], [], []
    for m in metrics:
        best = {}
        for t in tasks:
            vals = [cell.get((agent_key(a), t, m), (math.nan, math.nan))[0] for a in agents]
            finite = [v for v in vals if np.isfinite(v)]
            if finite and bold_best and len(agents) > 1:
                best[t] = (min if METRIC_BETTER.get(m, "higher") == "lower" else max)(finite)
        for a in agents:
            groups.append(_metric_heading(m))
            labels.append(agent_label(a))
            r, b = [], []
            for t in tasks:
                mean, std = cell.get((agent_key(a), t, m), (math.nan, math.nan))
                text = f"{_fmt(mean, decimals)} ± {_fmt(std, decimals)}" if np.isfinite(mean) else "n/a"
                if show_ci and np.isfinite(mean):
                    lo, hi = interval.get((agent_key(a), t, m), (math.nan, math.nan))
                    text += f" [{_fmt(lo, decimals)}, {_fmt(hi, decimals)}]"
                r.append(text)
                b.append(t in best and np.isfinite(mean) and round(mean, decimals) == round(best[t], decimals))
            rows.append(r)
            bold.append(b)
    if caption is None and robot is not None:
        caption = f"{ROBOT_LABELS.get(robot, robot)}: mean ± std over seeds"
    return Table(columns=list(tasks), groups=groups, labels=labels, rows=rows, bold=bold, caption=caption)


def compare_with_paper(frame: pd.DataFrame, robot: str, reference: str = "printed") -> pd.DataFrame:
    """This reproduction next to the paper's printed numbers, one row per cell of Table I/II.

    Columns: robot, agent, task, metric, paper_mean, paper_std (as printed), paper_std_logs (the
    std the authors' logs give; differs only at the known misprint), mean, std (ours),
    diff = mean - paper_mean, diff_in_std = diff / paper_std (how many of the paper's standard
    deviations apart), within_print (both mean and std within 0.6 of the last printed digit,
    the std compared with what the logs give), note.
    """
    df = _select(frame, robot)
    cell = {(r.agent, r.task, r.metric): (r.mean, r.std) for r in df.itertuples()}
    rows = []
    table = _paper.PAPER_TABLES[robot]
    for metric in _paper.PAPER_METRICS:
        for agent in _paper.PAPER_AGENTS:
            for task in _paper.PAPER_TASKS:
                pm_s, ps_s = table[metric][agent][task]
                mis = _paper.KNOWN_MISPRINTS.get((robot, metric, agent, task, "std"))
                ps_logs_s = mis[1] if mis else ps_s
                mean, std = cell.get((agent, task, metric), (math.nan, math.nan))
                pm, ps, ps_logs = float(pm_s), float(ps_s), float(ps_logs_s)
                diff = mean - pm
                ok = (abs(diff) <= _paper.paper_tolerance(pm_s) + 1e-9
                      and abs(std - ps_logs) <= _paper.paper_tolerance(ps_logs_s) + 1e-9)
                rows.append({
                    "robot": robot, "agent": agent, "task": task, "metric": metric,
                    "paper_mean": pm, "paper_std": ps, "paper_std_logs": ps_logs,
                    "paper_mean_printed": pm_s, "paper_std_printed": ps_s,
                    "mean": mean, "std": std, "diff": diff,
                    "diff_in_std": diff / ps if ps else math.nan,
                    "within_print": bool(ok),
                    "note": mis[2] if mis else "",
                })
    return pd.DataFrame(rows)


def comparison_table(frame: pd.DataFrame, robot: str, decimals: int = 1) -> Table:
    """Side-by-side table "paper vs this reproduction": per task, paper, ours and Δ/σ.

    Δ/σ = (our mean - paper mean) / paper std. The paper's cells are shown as printed; the
    misprinted one is marked † with a note.
    """
    cmp_df = compare_with_paper(frame, robot)
    cols, groups_h = [], []
    for t in _paper.PAPER_TASKS:
        groups_h.append((t, 3))
        cols += ["paper", "ours", "Δ/σ"]
    groups, labels, rows, bold, notes = [], [], [], [], []
    for metric in _paper.PAPER_METRICS:
        for agent in _paper.PAPER_AGENTS:
            groups.append(_metric_heading(metric))
            labels.append(agent_label(agent))
            r = []
            for t in _paper.PAPER_TASKS:
                row = cmp_df[(cmp_df.metric == metric) & (cmp_df.agent == agent) & (cmp_df.task == t)].iloc[0]
                mark = "†" if row.note else ""
                if row.note and row.note not in notes:
                    notes.append("† " + row.note)
                r += [
                    f"{row.paper_mean_printed} ± {row.paper_std_printed}{mark}",
                    f"{_fmt(row['mean'], decimals)} ± {_fmt(row['std'], decimals)}",
                    f"{row.diff_in_std:+.2f}" if np.isfinite(row.diff_in_std) else "n/a",
                ]
            rows.append(r)
            bold.append([False] * len(r))
    caption = f"{ROBOT_LABELS.get(robot, robot)}: the paper's table vs this reproduction"
    return Table(columns=cols, groups=groups, labels=labels, rows=rows, bold=bold, caption=caption,
                 notes=notes, column_groups=groups_h)


def to_json_summary(aggregated: Mapping[str, Mapping[str, Mapping[str, float]]]) -> dict:
    """``{task: {metric: {"mean", "std", "n", "ci_low", "ci_high"}}}`` with NaN as None.

    ``ci_low``/``ci_high`` are :func:`aggregate`'s percentile bootstrap interval of the mean over
    seeds (95 % unless aggregated otherwise); None where it was not computed.
    """
    def clean(x):
        return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x
    return {
        task: {m: {"mean": clean(float(s["mean"])), "std": clean(float(s["std"])), "n": int(s["n"]),
                   "ci_low": clean(float(s.get("ci_low", math.nan))),
                   "ci_high": clean(float(s.get("ci_high", math.nan)))}
               for m, s in by_metric.items()}
        for task, by_metric in aggregated.items()
    }
