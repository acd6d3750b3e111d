"""The inert-EWC evidence tables: what they read from the logs, checked on hand-made logs."""

from __future__ import annotations

import numpy as np
import pandas as pd

from safecl import columns as C
from safecl import metrics as M
from safecl.analysis import inert_ewc as E


def run(seed: int, stop: float, ewc: float, n: int = 400) -> M.Run:
    epochs = np.arange(1, n + 1, dtype=float)
    df = pd.DataFrame({C.RETURN_SAFEPO: 10.0 * epochs, C.STOP_ITER: np.where(epochs <= 50, 10.0, stop),
                       C.LOSS_EWC: np.where(epochs <= 50, 0.0, ewc * epochs)})
    return M.Run(progress=df, config={"seed": seed})


def test_tables_read_returns_passes_and_the_logged_penalty():
    live, frozen = [run(0, 2.0, 0.5), run(1, 4.0, 0.7)], [run(0, 40.0, 0.0001)]
    first = E.first_task_table({"live": live}).iloc[0]
    # return at epoch 10 is 100 for both seeds; 10 passes in every first-task epoch
    assert first["return, epoch 10"] == "100 ± 0" and first["mean StopIter, epochs 1-50"] == "10.0 ± 0.0"
    after = E.after_first_task_table({"live": live, "ours, frozen anchors": frozen}).set_index("runs")
    # passes after the first task: 2 and 4 (mean 3 ± 1); the penalty at epoch 100: 50 and 70
    assert after.loc["live", "mean StopIter after the first task"] == "3.0 ± 1.0"
    assert after.loc["live", "Loss_ewc, epoch 100"] == "60.0 ± 10.0"
    assert after.loc["ours, frozen anchors", "Loss_ewc, epoch 400"] == "0.04 ± 0.00"
    start = E.revisit_start_table({"seed 0": live[0]}).iloc[0]
    assert start["StopIter, epochs 52-65"] == "2 to 2" and start["return at epoch 65"] == "650"
