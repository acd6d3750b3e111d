"""The max-T permutation test against splits counted by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safecl.reporting.permutation import max_t_test


def test_two_against_two_counts_the_splits_by_hand():
    # Runs 0, 1 | 2, 3 on one cell. The six splits' |mean difference|: {0,1} 2, {0,2} 1, {0,3} 0,
    # {1,2} 0, {1,3} 1, {2,3} 2; two of six reach the observed 2.
    r = max_t_test([[0.0], [1.0]], [[2.0], [3.0]])
    assert r.exact and r.splits == 6
    assert r.p_value == pytest.approx(2 / 6)
    assert r.adjusted[0] == pytest.approx(2 / 6)


def test_separated_groups_of_five_give_the_smallest_p_the_test_can():
    # The observed split and its mirror are the only two as extreme: 2 / C(10, 5).
    x = np.arange(5, dtype=float)[:, None]
    r = max_t_test(x, x + 100)
    assert r.splits == 252 and r.p_value == pytest.approx(2 / 252)


def test_identical_groups_are_never_told_apart():
    x = np.array([[1.0, 5.0], [2.0, 7.0], [3.0, 9.0]])
    r = max_t_test(x, x.copy())
    assert r.p_value == pytest.approx(1.0) and np.allclose(r.adjusted, 1.0)


def test_the_adjustment_covers_the_family_and_never_lowers_a_cells_p():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=(5, 12)), rng.normal(size=(5, 12))
    y[:, 4] += 10.0  # one cell differs clearly, the eleven others not
    r = max_t_test(x, y)
    assert r.p_value == pytest.approx(r.adjusted.min()) and np.argmin(r.adjusted) == 4
    assert r.adjusted[4] == pytest.approx(2 / 252)
    for j in range(12):  # one cell alone, the same splits: its plain permutation p
        alone = max_t_test(x[:, [j]], y[:, [j]]).p_value
        assert r.adjusted[j] >= alone - 1e-12


def test_cells_without_a_value_in_every_run_leave_the_family_and_flat_cells_tell_nothing():
    x = np.array([[0.0, 1.0, 7.0], [1.0, math.nan, 7.0]])
    y = np.array([[2.0, 3.0, 7.0], [3.0, 4.0, 7.0]])
    r = max_t_test(x, y)
    assert math.isnan(r.adjusted[1])
    assert r.adjusted[2] == pytest.approx(1.0)  # no spread over the runs: t = 0 under every split
    assert r.p_value == pytest.approx(2 / 6)


def test_many_runs_sample_the_splits_and_count_the_observed_one():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(20, 3)), rng.normal(size=(20, 3)) + 3.0
    r = max_t_test(x, y, max_splits=999)
    assert not r.exact and r.splits == 1000
    assert r.p_value == pytest.approx(1 / 1000)  # no random split is as extreme as a shift of 3 sd
    same = max_t_test(x, rng.normal(size=(20, 3)), max_splits=999)
    assert 0.01 < same.p_value <= 1.0


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="same cells"):
        max_t_test(np.zeros((2, 3)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="at least one run"):
        max_t_test(np.zeros((0, 3)), np.zeros((2, 3)))
