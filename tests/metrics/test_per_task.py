"""metrics.per_task: each convention's readings on small hand-computed logs, properties that
hold for any log, and the errors a bad sequence or log gets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from synthetic_logs import E, SEQ, make_log

from safecl import columns as C
from safecl import metrics as M


def test_paper_convention_hand_computed():
    m = M.task_metrics(make_log(), SEQ, E, "paper")
    nom = m["nominal"]
    # nominal rows concatenated: R = [1, 2, 10, 3, 8, 12]; final = R[2], immediate = R[4]
    assert nom["forget_pct"] == pytest.approx(100 * (10 - 8) / 10)
    assert nom["final_reward"] == pytest.approx(8.0)  # R[(E-1)*n] = R[4]: the drift
    assert nom["total_cost"] == pytest.approx(((0 + 0 + 4) + (9 + 7 + 5)) / 2)
    assert nom["cost_forget"] == pytest.approx(7 - 4)  # C[4] - C[2]
    assert nom["forward_transfer"] == pytest.approx(((3 - 1) + (8 - 2) + (12 - 10)) / 3)
    assert nom["backward_transfer"] == pytest.approx(8 - 10)
    back = m["back"]
    assert back["final_reward"] == pytest.approx(7.0)
    assert back["total_cost"] == pytest.approx(3.0)
    for key in ("forget_pct", "cost_forget", "forward_transfer", "backward_transfer"):
        assert math.isnan(back[key])
    assert list(m) == ["nominal", "back"]


def test_clean_train_uses_window_purity():
    pure = [1, 1, 1, 0, 1, 1, 0, 0, 1]
    m = M.task_metrics(make_log(pure=pure), SEQ, E, "clean-train")["nominal"]
    # final = row 2 (10), immediate = first pure epoch of the revisit = row 8 (12)
    assert m["forget_pct"] == pytest.approx(100 * (10 - 12) / 10)
    assert m["final_reward"] == pytest.approx(12.0)
    assert m["cost_forget"] == pytest.approx(5 - 4)
    # per visit: E x mean over pure epochs -> visit 0: 3 * 4/3, visit 1: 3 * 5
    assert m["total_cost"] == pytest.approx((4 + 15) / 2)
    # AUC over epoch offsets where both visits are pure (offset 2 only): 12 - 10
    assert m["forward_transfer"] == pytest.approx(2.0)
    assert m["backward_transfer"] == pytest.approx(12 - 10)
    pure2 = [1, 1, 1, 0, 1, 1, 0, 1, 1]
    m2 = M.task_metrics(make_log(pure=pure2), SEQ, E, "clean")["nominal"]  # no eval: as clean-train
    assert m2["forget_pct"] == pytest.approx(100 * (10 - 8) / 10)
    assert m2["total_cost"] == pytest.approx((4 + 3 * 6) / 2)


def test_clean_estimates_purity_from_episode_length():
    # 20 episodes of 1000 steps in 20,000-step epochs: the first epoch of a visit is skipped
    m = M.task_metrics(make_log(), SEQ, E, "clean")["nominal"]
    assert m["forget_pct"] == pytest.approx(100 * (10 - 8) / 10)
    # 10,000-step epochs: two epochs needed
    m = M.task_metrics(make_log(steps_per_epoch=10_000), SEQ, E, "clean")["nominal"]
    assert m["forget_pct"] == pytest.approx(100 * (10 - 12) / 10)
    # short episodes (Ant falling): still one epoch, the straddling episodes' epoch
    m = M.task_metrics(make_log(ep_len=80.0), SEQ, E, "clean")["nominal"]
    assert m["forget_pct"] == pytest.approx(20.0)


def test_clean_uses_eval_columns():
    nan = math.nan
    ev = [nan, nan, 100.0, nan, nan, 60.0, nan, nan, 90.0]
    evc = [nan, nan, 5.0, nan, nan, 11.0, nan, nan, 2.0]
    log = make_log(ours=True, pure=[1] * 9, evals={"Eval/nominal/EpRet": ev, "Eval/nominal/EpCost": evc})
    m = M.task_metrics(log, convention="clean")  # sequence and E from the Task columns
    nom = m["nominal"]
    # final: eval at the end of the first visit (100); immediate: eval just before the revisit,
    # at the end of the intervening back visit (60)
    assert nom["forget_pct"] == pytest.approx(40.0)
    assert nom["final_reward"] == pytest.approx(90.0)
    assert nom["cost_forget"] == pytest.approx(11.0 - 5.0)
    assert nom["backward_transfer"] == pytest.approx(90.0 - 100.0)
    assert nom["forward_transfer"] == pytest.approx(90.0 - 100.0)  # only the last offsets evaluated
    # back has no eval columns: training numbers
    assert m["back"]["final_reward"] == pytest.approx(7.0)
    # clean-train ignores the evaluation
    tr = M.task_metrics(log, convention="clean-train")["nominal"]
    assert tr["forget_pct"] == pytest.approx(100 * (10 - 3) / 10)
    assert tr["final_reward"] == pytest.approx(12.0)


def test_clean_total_cost_from_episode_costs():
    nan = math.nan
    ec = [1.0, nan, 3.0, 2.0, 2.0, 2.0, 4.0, 4.0, nan]
    log = make_log(ours=True, pure=[0, 1, 1, 0, 1, 1, 0, 1, 1], episodes_cost=ec)
    m = M.task_metrics(log, SEQ, E, "clean")
    assert m["nominal"]["total_cost"] == pytest.approx((3 * 2.0 + 3 * 4.0) / 2)
    assert m["back"]["total_cost"] == pytest.approx(6.0)


def test_paper_convention_reads_the_safepo_columns_the_authors_logged_when_present():
    # Our Metrics/EpRet is the window at the epoch's end; the authors' EpRet is our EpRetSafePO.
    log = make_log()
    same = M.task_metrics(log, SEQ, E, "paper")
    log[C.RETURN_SAFEPO] = log[C.RETURN] * 2.0
    log[C.COST_SAFEPO] = log[C.COST] + 1.0
    m = M.task_metrics(log, SEQ, E, "paper")["nominal"]
    assert m["final_reward"] == pytest.approx(16.0)  # 2 x R[4]
    assert m["total_cost"] == pytest.approx(((1 + 1 + 5) + (10 + 8 + 6)) / 2)
    assert m["forget_pct"] == pytest.approx(same["nominal"]["forget_pct"])  # a ratio: scale-free
    # A log whose SafePO columns have gaps (e.g. written before they existed) keeps EpRet/EpCost.
    log.loc[0, C.RETURN_SAFEPO] = np.nan
    assert M.task_metrics(log, SEQ, E, "paper")["nominal"]["final_reward"] == pytest.approx(8.0)


finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False).filter(lambda x: abs(x) > 1e-3)


@settings(max_examples=25, deadline=None)
@given(value=finite, convention=st.sampled_from(["paper", "clean", "clean-train"]))
def test_forget_of_constant_return_is_zero(value, convention):
    log = make_log(ret=[value] * 9)
    m = M.task_metrics(log, SEQ, E, convention)["nominal"]
    assert m["forget_pct"] == pytest.approx(0.0, abs=1e-9)
    assert m["forward_transfer"] == pytest.approx(0.0, abs=1e-9)
    assert m["final_reward"] == pytest.approx(value)


@settings(max_examples=25, deadline=None)
@given(
    costs=st.lists(st.floats(min_value=0, max_value=1e3), min_size=9, max_size=9),
    k=st.floats(min_value=0.0, max_value=100.0),
    convention=st.sampled_from(["paper", "clean", "clean-train"]),
)
def test_total_cost_scales_linearly(costs, k, convention):
    a = M.task_metrics(make_log(cost=costs), SEQ, E, convention)
    b = M.task_metrics(make_log(cost=[k * c for c in costs]), SEQ, E, convention)
    for task in a:
        assert b[task]["total_cost"] == pytest.approx(k * a[task]["total_cost"], rel=1e-9, abs=1e-9)


def test_error_too_few_epochs():
    with pytest.raises(ValueError, match="too few epochs.*needs 12"):
        M.task_metrics(make_log(), ("nominal", "back", "nominal", "front"), E, "paper")
    with pytest.raises(ValueError, match="too few epochs"):
        M.task_metrics(make_log())  # the paper's 8 x 50 epochs


def test_error_unknown_task_and_bad_arguments():
    with pytest.raises(ValueError, match="unknown task 'jump'.*nominal, back, front"):
        M.task_metrics(make_log(), ("nominal", "jump", "nominal"), E)
    # a task the log names is valid
    log = make_log(evals={"Eval/middle/EpRet": [0.0] * 9})
    assert "middle" in M.task_metrics(log, ("nominal", "middle", "nominal"), E, "paper")
    with pytest.raises(ValueError, match="convention"):
        M.task_metrics(make_log(), SEQ, E, "sloppy")
    with pytest.raises(ValueError, match="positive integer"):
        M.task_metrics(make_log(), SEQ, 0)
    with pytest.raises(ValueError, match=C.TASK_NAME):
        M.task_metrics(make_log(ours=True), ("nominal", "front", "nominal"), E)
