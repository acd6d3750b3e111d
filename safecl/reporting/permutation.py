"""Are two sets of runs one distribution? A permutation test over many cells at once.

A per-cell 95% interval, read over the twelve cells of a Table I/II comparison (three metrics and
forgetting in return units, three tasks), tells some cells apart by chance alone: about
0.05 x 12 = 0.6 of them when nothing differs. The question "do these two agents behave the
same?" is one hypothesis about all cells, and this module tests it as one:

- under the null hypothesis the ``n + m`` runs are exchangeable, so every way of splitting them
  into groups of ``n`` and ``m`` is equally likely (all ``C(n + m, n)`` splits when there are few,
  else a random sample of them);
- per cell ``j`` the statistic is ``t_j = |mean_A - mean_B| / s_j``, with ``s_j`` the standard
  deviation of cell ``j`` over all runs (the same under every split, so it only puts the cells on
  one scale); the family's statistic is ``T = max_j t_j``;
- the family's p-value is the share of splits whose ``T`` reaches the observed one, and each
  cell's adjusted p-value the share whose ``T`` reaches that cell's observed ``t_j`` (the
  single-step max-T adjustment of Westfall and Young, *Resampling-Based Multiple Testing*, 1993),
  which holds the chance of telling any cell apart by accident at the chosen level.

With five runs a side there are 252 splits, and the smallest p-value the test can give is
2/252 (a split and its mirror image give the same ``T``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np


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
    ``C(n + m, n)`` exceeds ``max_splits``, ``max_splits`` random splits stand in for them,
    and the observed split counts as one (p is then ``(1 + hits) / (1 + samples)``).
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
