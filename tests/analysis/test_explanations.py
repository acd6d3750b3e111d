"""Explanations of far-off cells: they measure what they claim and say when it stops holding."""

from __future__ import annotations

import numpy as np
import pandas as pd

from safecl import columns as C
from safecl import metrics as M
from safecl.analysis import explanations as X
from safecl.study import PAPER_EPOCHS_PER_TASK, PAPER_SEQUENCE


def paper_run(seed: int, returns: np.ndarray, cost: float = 0.0) -> M.Run:
    n = len(PAPER_SEQUENCE) * PAPER_EPOCHS_PER_TASK
    df = pd.DataFrame({C.RETURN_SAFEPO: returns, C.COST_SAFEPO: np.full(n, cost),
                       C.RETURN: returns, C.COST: np.full(n, cost)})
    return M.Run(progress=df, config={"seed": seed}, name=f"seed{seed}")


def flat(seed: int, level: float, cost: float = 0.0) -> M.Run:
    return paper_run(seed, np.full(len(PAPER_SEQUENCE) * PAPER_EPOCHS_PER_TASK, level), cost)


def test_one_seed_out_names_the_seed_and_holds_only_when_the_others_agree():
    # Total Cost of a task: the sum of its visits' costs over the visits' mean, E = 50 epochs
    runs = [flat(s, 100.0, cost) for s, cost in enumerate((10.0, 12.0, 14.0, 90.0))]
    evidence = X.Evidence("halfcheetah", {"ppo-ewc": runs})
    found = X.one_seed_out(evidence, "ppo-ewc", "nominal", "total_cost", paper_mean=600.0, paper_std=50.0)
    assert found.holds
    assert "seed 3, 4,500" in found.text and "the other 3 (500 to 700)" in found.text
    apart = X.one_seed_out(evidence, "ppo-ewc", "nominal", "total_cost", paper_mean=2000.0, paper_std=50.0)
    assert not apart.holds  # every seed is far: not one seed's doing


def test_ratio_near_zero_sees_the_first_revisit_decide_forget_pct():
    E = PAPER_EPOCHS_PER_TASK
    def run(seed, first_left):
        returns = np.full(len(PAPER_SEQUENCE) * E, 1000.0)
        returns[:E] = first_left          # the first nominal visit ends near 0
        return paper_run(seed, returns)
    ours = X.Evidence("ant", {"ppo-ewc": [run(0, 10.0), run(1, 20.0)]}, {"ppo-ewc": [run(0, 40.0), run(1, 50.0)]})
    found = X.ratio_near_zero(ours, "ppo-ewc", "nominal", "forget_pct", 0.0, 1.0)
    # (10 - 1000) / 10 = -9900 %, (20 - 1000) / 20 = -4900 %: mean -7400 %; later revisits 0 %
    assert found.holds and "-7,400 % for ours" in found.text and "+0 % and +0 %" in found.text
    steady = X.Evidence("ant", {"ppo-ewc": [flat(0, 1000.0), flat(1, 1000.0)]}, {"ppo-ewc": [flat(0, 900.0)]})
    assert not X.ratio_near_zero(steady, "ppo-ewc", "nominal", "forget_pct", 0.0, 1.0).holds


def _off_cells(*rows):
    return pd.DataFrame([dict(zip(("agent", "metric", "task", "paper_mean", "paper_std", "diff_in_std"), row))
                         for row in rows])


def test_explain_writes_a_line_per_explained_cell_with_its_measured_text_or_why_it_no_longer_holds():
    runs = [flat(s, 100.0, cost) for s, cost in enumerate((10.0, 12.0, 14.0, 90.0))]
    evidence = X.Evidence("halfcheetah", {"ppo-ewc": runs})
    assert X.EXPLANATIONS[("halfcheetah", "ppo-ewc", "total_cost", "front")] is X.one_seed_out
    holding = X.one_seed_out(evidence, "ppo-ewc", "front", "total_cost", 600.0, 50.0)
    stale = X.one_seed_out(evidence, "ppo-ewc", "front", "total_cost", 2000.0, 50.0)
    assert holding.holds and not stale.holds
    name = f"**{M.agent_label('ppo-ewc')} {M.METRIC_LABELS['total_cost']} front**"
    lines = X.explain(evidence, _off_cells(
        ("ppo-ewc", "total_cost", "front", 600.0, 50.0, 3.31),
        ("ppo-ewc", "total_cost", "back", 600.0, 50.0, 4.0),    # no explanation written: no line
        ("ppo-ewc", "total_cost", "front", 2000.0, 50.0, -2.5),
    ))
    assert lines == [
        f"{name} (+3.3 std): {holding.text}",
        f"{name} (-2.5 std): the explanation written for this cell no longer describes these runs. "
        f"What it measures now: {stale.text}",
    ]
    # the explanations are per robot: the same cell of another robot has none
    assert X.explain(X.Evidence("ant", {"ppo-ewc": runs}),
                     _off_cells(("ppo-ewc", "total_cost", "front", 600.0, 50.0, 3.31))) == []


def test_an_explanation_without_the_runs_it_reads_does_not_hold():
    few = X.Evidence("halfcheetah", {"ppo-ewc": [flat(0, 100.0), flat(1, 100.0)]})
    assert X.one_seed_out(few, "ppo-ewc", "nominal", "total_cost", 0.0, 1.0) == X.Finding(
        False, "too few seeds to single one out")
    for explanation in (X.slow_first_task, X.carries_less_back, X.ratio_near_zero):
        found = explanation(few, "ppo-ewc", "nominal", "forget_pct", 0.0, 1.0)
        assert not found.holds and found.text == "needs our runs and the authors' published logs"


def test_the_validation_ablations_leave_out_the_folders_of_more_seeds(tmp_path):
    from safecl.analysis import explanations as X
    from safecl.analysis import validation as V

    for name in (*V.SEED_FOLDERS, "grad_clip-joint"):
        (tmp_path / name).mkdir()
    assert list(X.validation_ablations(tmp_path)) == ["grad_clip-joint"]
