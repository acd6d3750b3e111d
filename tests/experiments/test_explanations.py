"""Explanations of far-off cells: they measure what they claim and say when it stops holding."""

from __future__ import annotations

import numpy as np
import pandas as pd

from safecl import columns as C
from safecl import metrics as M
from safecl.experiments import explanations as X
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


def test_the_results_notebook_types_no_measured_number_into_its_explanations():
    import nbformat

    from safecl.paths import project_root

    notebook = nbformat.read(project_root() / "notebooks" / "results.ipynb", as_version=4)
    code = "\n".join(c.source for c in notebook.cells if c.cell_type == "code")
    assert "FOUND" not in code and "X.explain(" in code
