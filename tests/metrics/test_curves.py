"""metrics.curves: the numbers behind the learning-curve figures, without drawing."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from safecl import columns as C
from safecl import metrics as M


def _run(values, name="r", steps=None) -> M.Run:
    n = len(values)
    df = pd.DataFrame({C.RETURN: values, C.COST: np.zeros(n),
                       C.TOTAL_STEPS: steps if steps is not None else np.arange(1, n + 1) * 10.0})
    return M.Run(progress=M.check_progress(df), name=name)


def test_stack_runs_aligns_seeds_epoch_by_epoch_and_cuts_to_the_shortest():
    x, Y = M.stack_runs([_run([1.0, 2.0, 3.0]), _run([3.0, 4.0])], C.RETURN)
    assert x.tolist() == [10.0, 20.0]
    assert Y.tolist() == [[1.0, 2.0], [3.0, 4.0]]
    with pytest.raises(ValueError, match="no column"):
        M.stack_runs([_run([1.0])], C.KL)


def test_smoothed_is_a_centred_moving_average_and_one_leaves_the_rows_alone():
    Y = np.array([[0.0, 3.0, 6.0]])
    assert M.smoothed(Y, 1) is Y
    assert M.smoothed(Y, 3).tolist() == [[1.5, 3.0, 4.5]]


def test_run_steps_falls_back_to_epochs_times_steps_per_epoch():
    run = _run([1.0, 2.0])
    run.progress = run.progress.drop(columns=[C.TOTAL_STEPS])
    run.config = {"steps_per_epoch": 500}
    assert M.run_steps(run).tolist() == [500.0, 1000.0]
