"""The book's statistics over seeds, in one module: bootstrap intervals, Welch's t, the max-T
permutation test and the rliable-style aggregates.

Every chapter compares agents over a handful of seeds (two to five), so each of its numbers
comes with an interval computed the same way, here, or with none. The module imports numpy only,
so that :mod:`safecl.metrics`, :mod:`safecl.reporting`, :mod:`safecl.studies` and
:mod:`safecl.analysis` can all import it.

**The percentile bootstrap.** A sample of n values (one per seed, or per run) is resampled with
replacement ``reps`` times (B); the statistic of each resample is computed; the interval at
confidence c is the pair of quantiles at the levels (:func:`quantile_levels`)

    q_lo = (1 - c) / 2,    q_hi = 1 - q_lo        (0.025 and 0.975 for c = 0.95)

of those B values, with numpy's default (linear) interpolation (:func:`percentile_interval`).
The statistics bootstrapped here:

- the mean over seeds, :func:`mean_interval`: ``theta* = mean(x*)``;
- a paired mean difference, :func:`paired_interval`: ``theta* = mean(d*)`` with ``d = x - y``
  seed by seed (the same as :func:`mean_interval` of the differences);
- the difference of two independent means, :func:`difference_interval`:
  ``theta* = mean(x*) - mean(y*)``, each side resampled on its own;
- a ratio of sums over units, :func:`ratio_interval`: ``theta* = sum(a*) / sum(b*)``, whole
  units (seeds) resampled, each unit carrying its own numerator and denominator;
- any statistic of several groups' means (:func:`bootstrap_means`, one group after another).

**The conventions**, one for every function, so that the same inputs give the same interval
wherever it is computed:

- ``reps = 10_000`` resamples (:data:`REPS`; the rliable-style comparison uses 2,000) and
  ``confidence = 0.95`` (:data:`CONFIDENCE`) unless a caller says otherwise;
- ``seed`` is an ``int`` or a :class:`numpy.random.Generator` (:func:`generator`): an int starts
  a fresh ``np.random.default_rng(seed)`` (default ``0``), so an interval does not depend on what
  was computed before it; a Generator is drawn from where it stands, for a table whose cells
  are drawn one after another from one stream;
- a resample of n values is one row of ``rng.integers(0, n, size=(reps, n))``
  (:func:`resample_indices`): all B resamples are drawn at once, as a (B, n) array of indices;
  two groups are drawn in the order they are named (the first group's B x n indices, then the
  second's);
- below :data:`MIN_SEEDS` values there is no interval (NaN, and nothing is drawn): a bootstrap
  of two values is their range, not an interval. Callers that keep a smaller minimum say so;
- a constant sample (:func:`mean_interval`) gives the interval ``(x, x)`` without drawing.

**The max-T permutation test** (:func:`max_t_test`), whether two sets of runs are one
distribution over many cells at once (Westfall and Young, *Resampling-Based Multiple Testing*,
1993):

- under the null hypothesis the ``n + m`` runs are exchangeable, so every way of splitting them
  into groups of ``n`` and ``m`` is equally likely (all ``C(n + m, n)`` splits when there are few,
  else a random sample of them);
- per cell ``j`` the statistic is ``t_j = |mean_A - mean_B| / s_j``, with ``s_j`` the standard
  deviation of cell ``j`` over all runs (the same under every split, so it only puts the cells on
  one scale); the family's statistic is ``T = max_j t_j``;
- the family's p-value is the share of splits whose ``T`` reaches the observed one, and each
  cell's adjusted p-value the share whose ``T`` reaches that cell's observed ``t_j`` (the
  single-step max-T adjustment), which holds the chance of telling any cell apart by accident at
  the chosen level. A per-cell 95% interval read over the twelve cells of a table tells about
  0.05 x 12 = 0.6 of them apart by chance alone; the max-T test reads the table as one
  hypothesis.

With five runs a side there are 252 splits, and the smallest p-value the test can give is
2/252 (a split and its mirror image give the same ``T``).

**The rliable-style statistics** (Agarwal et al., *Deep Reinforcement Learning at the Edge of
the Statistical Precipice*, NeurIPS 2021), over a ``(runs, tasks)`` matrix of one score per run
and task: the interquartile mean (:func:`iqm`), the stratified bootstrap
(:func:`stratified_bootstrap_ci`: the runs resampled within each task), and the probability of
improvement (:func:`probability_of_improvement`, with its interval
:func:`improvement_interval`). The comparison built on them, with agents' labels and tables, is
:mod:`safecl.reporting.stats`.

**Welch's t** (:func:`welch_t`) for two means with unequal variances, with its
Welch-Satterthwaite degrees of freedom.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

MIN_SEEDS = 3
"""Fewer values than this get a mean but no interval (issue 38): the percentile bootstrap of two
values is their range, and of one value that value."""

REPS = 10_000
"""Bootstrap resamples, unless a caller says otherwise."""

CONFIDENCE = 0.95
"""The intervals' level, unless a caller says otherwise."""

NAN_INTERVAL = (math.nan, math.nan)
"""What a function returns where it gives no interval."""


# ---------------------------------------------------------------------------------------------
# The percentile bootstrap.
# ---------------------------------------------------------------------------------------------

def generator(seed: int | np.random.Generator = 0) -> np.random.Generator:
    """The generator a function draws from: a fresh ``np.random.default_rng(seed)`` for an int,
    ``seed`` itself (drawn from where it stands) for a :class:`numpy.random.Generator`."""
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


def quantile_levels(confidence: float = CONFIDENCE) -> tuple[float, float]:
    """``(q_lo, q_hi)`` with ``q_lo = (1 - confidence) / 2`` and ``q_hi = 1 - q_lo``.

    ``q_lo`` is rounded to 12 decimals, so that the floating-point error of ``1 - confidence``
    does not move it: 0.95 gives exactly ``(0.025, 0.975)``, the levels of
    ``np.percentile(x, [2.5, 97.5])``.
    """
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    low = round((1.0 - confidence) / 2.0, 12)
    return low, 1.0 - low


def percentile_interval(values: Sequence[float] | np.ndarray, confidence: float = CONFIDENCE,
                        finite_only: bool = False) -> tuple[float, float]:
    """The percentile interval of a bootstrap distribution: the :func:`quantile_levels` quantiles
    of ``values`` (numpy's linear interpolation between order statistics).

    A NaN among ``values`` makes the interval NaN, unless ``finite_only``, which drops the
    non-finite values first (a resample whose statistic is undefined, as a task left with no
    finite score); nothing left gives NaN.
    """
    values = np.asarray(values, dtype=float).ravel()
    if finite_only:
        values = values[np.isfinite(values)]
    if values.size == 0:
        return NAN_INTERVAL
    low, high = np.quantile(values, quantile_levels(confidence))
    return float(low), float(high)


def resample_indices(n: int, reps: int = REPS, seed: int | np.random.Generator = 0) -> np.ndarray:
    """``(reps, n)`` indices into n values, drawn with replacement:
    ``rng.integers(0, n, size=(reps, n))``, one row per resample."""
    return generator(seed).integers(0, n, size=(reps, n))


def bootstrap_means(values: Sequence[float] | np.ndarray, reps: int = REPS,
                    seed: int | np.random.Generator = 0) -> np.ndarray:
    """The bootstrap distribution of a mean: ``(reps,)`` means ``mean(x[idx_b])`` of the
    resamples ``idx_b`` of :func:`resample_indices`. ``values`` must not be empty.

    With a Generator, several groups drawn one after another (``bootstrap_means(x, reps, rng)``,
    then ``bootstrap_means(y, reps, rng)``) give the joint distribution of their means, for any
    statistic of them (e.g. a difference, or a distance between three agents' means).
    """
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("the bootstrap of a mean needs at least one value")
    return x[resample_indices(len(x), reps, seed)].mean(axis=1)


def mean_interval(values: Sequence[float] | np.ndarray, confidence: float = CONFIDENCE,
                  reps: int = REPS, seed: int | np.random.Generator = 0,
                  min_seeds: int = MIN_SEEDS) -> tuple[float, float]:
    """The percentile bootstrap interval of the mean of ``values`` (one per seed, unpaired):
    the :func:`percentile_interval` of ``theta*_b = mean(x[idx_b])``, b = 1..reps.

    ``(nan, nan)`` with fewer than ``min_seeds`` values (and none at all); ``(x, x)`` when every
    value is ``x`` (nothing is drawn: every resample's mean is x). A NaN among the values gives
    ``(nan, nan)``.
    """
    x = np.asarray(values, dtype=float).ravel()
    if x.size == 0 or x.size < min_seeds:
        return NAN_INTERVAL
    if np.all(x == x[0]):
        return float(x[0]), float(x[0])
    return percentile_interval(bootstrap_means(x, reps, seed), confidence)


def paired_interval(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray,
                    confidence: float = CONFIDENCE, reps: int = REPS,
                    seed: int | np.random.Generator = 0,
                    min_seeds: int = MIN_SEEDS) -> tuple[float, float]:
    """The percentile bootstrap interval of the paired mean difference ``mean(x - y)``: the
    pairs ``d_i = x_i - y_i`` (seed i on both sides) are resampled whole,
    ``theta*_b = mean(d[idx_b])``. This is :func:`mean_interval` of the differences, with its
    conventions (fewer than ``min_seeds`` pairs: NaN; constant differences: ``(d, d)``)."""
    x, y = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"paired samples need as many values on each side, got {x.size} and {y.size}")
    return mean_interval(x - y, confidence, reps, seed, min_seeds)


def difference_interval(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray,
                        confidence: float = CONFIDENCE, reps: int = REPS,
                        seed: int | np.random.Generator = 0,
                        min_seeds: int = MIN_SEEDS) -> tuple[float, float]:
    """The percentile bootstrap interval of the difference of two independent means
    ``mean(x) - mean(y)``: each side resampled on its own (x's indices drawn first, then y's),
    ``theta*_b = mean(x[i_b]) - mean(y[j_b])``.

    ``(nan, nan)``, with nothing drawn, when a side has fewer than ``min_seeds`` values.
    """
    x, y = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
    if min(x.size, y.size) == 0 or min(x.size, y.size) < min_seeds:
        return NAN_INTERVAL
    rng = generator(seed)
    boot = bootstrap_means(x, reps, rng) - bootstrap_means(y, reps, rng)
    return percentile_interval(boot, confidence)


def ratio_interval(numerators: Sequence[float] | np.ndarray,
                   denominators: Sequence[float] | np.ndarray, confidence: float = CONFIDENCE,
                   reps: int = REPS, seed: int | np.random.Generator = 0,
                   min_seeds: int = MIN_SEEDS) -> tuple[float, float]:
    """The percentile bootstrap interval of a ratio of sums ``sum(a) / sum(b)`` over units (a
    unit, e.g. a seed, carries its numerator ``a_i`` and denominator ``b_i``): whole units are
    resampled, ``theta*_b = sum(a[idx_b]) / sum(b[idx_b])``.

    ``(nan, nan)``, with nothing drawn, with fewer than ``min_seeds`` units.
    """
    a, b = np.asarray(numerators, dtype=float).ravel(), np.asarray(denominators, dtype=float).ravel()
    if a.shape != b.shape:
        raise ValueError(f"one numerator and one denominator per unit, got {a.size} and {b.size}")
    if a.size == 0 or a.size < min_seeds:
        return NAN_INTERVAL
    pick = resample_indices(a.size, reps, seed)
    return percentile_interval(a[pick].sum(axis=1) / b[pick].sum(axis=1), confidence)


# ---------------------------------------------------------------------------------------------
# Welch's t.
# ---------------------------------------------------------------------------------------------

def welch_t(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """Welch's ``t = (mean(x) - mean(y)) / sqrt(s_x^2 / n_x + s_y^2 / n_y)`` and its
    Welch-Satterthwaite degrees of freedom
    ``df = (v_x + v_y)^2 / (v_x^2 / (n_x - 1) + v_y^2 / (n_y - 1))``, ``v = s^2 / n``, with the
    sample variances ``s^2`` (ddof = 1; each side needs two values). ``(nan, nan)`` when both
    sides are constant."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    v1, v2 = x.var(ddof=1) / len(x), y.var(ddof=1) / len(y)
    if v1 + v2 == 0:
        return float("nan"), float("nan")
    t = (x.mean() - y.mean()) / np.sqrt(v1 + v2)
    df = (v1 + v2) ** 2 / (v1**2 / (len(x) - 1) + v2**2 / (len(y) - 1))
    return float(t), float(df)


# ---------------------------------------------------------------------------------------------
# The max-T permutation test.
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class MaxTResult:
    """The outcome of :func:`max_t_test`."""

    p_value: float
    """The family's p-value: the chance, if the runs are exchangeable, of a largest standardised
    difference at least as large as the observed one."""
    adjusted: np.ndarray
    """Per cell, its max-T adjusted p-value (NaN for a cell some run has no value for)."""
    splits: int
    """How many splits the p-values count (the observed one included)."""
    exact: bool
    """Whether those are all the splits (else a random sample of them)."""


def max_t_test(x: np.ndarray, y: np.ndarray, max_splits: int = 200_000, seed: int = 0) -> MaxTResult:
    """Test whether the runs ``x`` (``(n, cells)``) and ``y`` (``(m, cells)``) are exchangeable.

    Cells with a non-finite value in any run are left out of the family (their adjusted p is NaN);
    a cell with no spread over all runs cannot tell the groups apart (``t = 0``). When
    ``C(n + m, n)`` exceeds ``max_splits``, ``max_splits`` random splits stand in for them
    (``argsort`` of ``np.random.default_rng(seed).random((max_splits, n + m))``, the first n of
    each row), and the observed split counts as one (p is then ``(1 + hits) / (1 + samples)``).
    """
    x, y = np.atleast_2d(np.asarray(x, dtype=float)), np.atleast_2d(np.asarray(y, dtype=float))
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x and y must have the same cells, got {x.shape} and {y.shape}")
    n, m = len(x), len(y)
    if n < 1 or m < 1:
        raise ValueError(f"each side needs at least one run, got {n} and {m}")
    pooled = np.vstack([x, y])
    usable = np.isfinite(pooled).all(axis=0)
    adjusted = np.full(pooled.shape[1], math.nan)
    if not usable.any():
        return MaxTResult(math.nan, adjusted, 0, True)
    values = pooled[:, usable]
    scale = values.std(axis=0, ddof=1)  # n + m >= 2 runs
    scale = np.where(scale > 0, scale, np.inf)  # no spread: t = 0 under every split

    total = math.comb(n + m, n)
    exact = total <= max_splits
    if exact:
        groups = np.array(list(itertools.combinations(range(n + m), n)), dtype=np.intp)
    else:
        rng = np.random.default_rng(seed)
        sampled = np.argsort(rng.random((max_splits, n + m)), axis=1)[:, :n]
        groups = np.vstack([np.arange(n)[None, :], sampled])
    # Either way the first split is the observed one (runs 0..n-1 are x), so it counts itself.
    sums = values.sum(axis=0)
    in_a = values[groups].sum(axis=1)  # (splits, cells)
    t = np.abs(in_a / n - (sums - in_a) / m) / scale
    observed, largest = t[0], t.max(axis=1)
    # A small tolerance, so that float noise does not decide whether a split ties the observed one.
    reaches = largest[:, None] >= observed[None, :] - 1e-12 * np.maximum(1.0, observed[None, :])
    adjusted[usable] = reaches.mean(axis=0)
    return MaxTResult(float(adjusted[usable].min()), adjusted, int(len(groups)), exact)


# ---------------------------------------------------------------------------------------------
# The rliable-style statistics over a (runs, tasks) matrix.
# ---------------------------------------------------------------------------------------------

def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all finite entries: drop the lowest and highest quarter, average.

    ``floor(n / 4)`` values are dropped at each end (``scipy.stats.trim_mean(x, 0.25)``, as
    rliable computes it).
    """
    x = np.sort(np.asarray(scores, dtype=float).ravel())
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan
    cut = int(0.25 * x.size)
    return float(x[cut: x.size - cut].mean())


def stratified_indices(rng: np.random.Generator, n_runs: int, n_tasks: int, reps: int) -> np.ndarray:
    """``(reps, n_runs, n_tasks)`` run indices, drawn with replacement within each task column:
    ``rng.integers(0, n_runs, size=(reps, n_runs, n_tasks))``."""
    return rng.integers(0, n_runs, size=(reps, n_runs, n_tasks))


def stratified_resample(scores: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``scores[idx[r, i, t], t]`` for every replicate r: the stratified resampled matrices."""
    return np.take_along_axis(scores[None], idx, axis=1)


def stratified_bootstrap_ci(scores: np.ndarray, statistic: Callable[[np.ndarray], float],
                            reps: int = 2000, confidence: float = CONFIDENCE,
                            seed: int | np.random.Generator = 0,
                            min_runs: int = MIN_SEEDS) -> tuple[float, float]:
    """Percentile interval of ``statistic`` over stratified bootstrap resamples of ``scores``.

    ``scores`` is ``(runs, tasks)``; each replicate resamples the runs within every task
    (:func:`stratified_indices`), and the interval is the :func:`percentile_interval` of the
    replicates' finite statistics. ``(nan, nan)``, with nothing drawn, with fewer than
    ``min_runs`` runs.
    """
    scores = np.asarray(scores, dtype=float)
    if scores.ndim != 2 or scores.shape[0] == 0:
        raise ValueError(f"scores must be a (runs, tasks) matrix, got shape {scores.shape}")
    if scores.shape[0] < min_runs:
        return NAN_INTERVAL
    rng = generator(seed)
    idx = stratified_indices(rng, scores.shape[0], scores.shape[1], reps)
    values = np.array([statistic(m) for m in stratified_resample(scores, idx)])
    return percentile_interval(values, confidence, finite_only=True)


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y): per task, the share of run pairs where X's score beats Y's (ties one half),
    averaged over tasks. ``x`` is ``(n, tasks)``, ``y`` is ``(m, tasks)``."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
        raise ValueError(f"x and y must be (runs, tasks) with the same tasks, got {x.shape} and {y.shape}")
    per_task = []
    for t in range(x.shape[1]):
        a, b = x[:, t][np.isfinite(x[:, t])], y[:, t][np.isfinite(y[:, t])]
        if a.size == 0 or b.size == 0:
            continue
        diff = a[:, None] - b[None, :]
        per_task.append(float((diff > 0).mean() + 0.5 * (diff == 0).mean()))
    return float(np.mean(per_task)) if per_task else math.nan


def improvement_interval(x: np.ndarray, y: np.ndarray, reps: int = 2000,
                         confidence: float = CONFIDENCE, seed: int | np.random.Generator = 0,
                         min_runs: int = MIN_SEEDS) -> tuple[float, float]:
    """The stratified bootstrap interval of :func:`probability_of_improvement` of ``x`` over
    ``y``: x's stratified indices drawn first, then y's, from one generator; the
    :func:`percentile_interval` of the replicates' finite values. ``(nan, nan)``, with nothing
    drawn, when a side has fewer than ``min_runs`` runs."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if min(len(x), len(y)) < min_runs:
        return NAN_INTERVAL
    rng = generator(seed)
    ix = stratified_resample(x, stratified_indices(rng, x.shape[0], x.shape[1], reps))
    iy = stratified_resample(y, stratified_indices(rng, y.shape[0], y.shape[1], reps))
    boot = np.array([probability_of_improvement(a, b) for a, b in zip(ix, iy)])
    return percentile_interval(boot, confidence, finite_only=True)
