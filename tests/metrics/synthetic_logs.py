"""Small hand-computable logs for the metrics tests: 3 visits (nominal, back, nominal) of 3 epochs."""

from __future__ import annotations

import numpy as np
import pandas as pd

from safecl import metrics as M


SEQ = ("nominal", "back", "nominal")


E = 3


RET = [1.0, 2.0, 10.0, 5.0, 6.0, 7.0, 3.0, 8.0, 12.0]


COSTS = [0.0, 0.0, 4.0, 1.0, 1.0, 1.0, 9.0, 7.0, 5.0]


def make_log(ret=RET, cost=COSTS, *, ours=False, pure=None, ep_len=1000.0, steps_per_epoch=20_000,
             evals=None, episodes_cost=None, episodes_ret=None):
    n = len(ret)
    df = pd.DataFrame({
        M.RETURN: ret,
        M.COST: cost,
        M.EP_LEN: [ep_len] * n,
        M.EPOCH: np.arange(1, n + 1),
        M.TOTAL_STEPS: np.arange(1, n + 1) * steps_per_epoch,
    })
    if ours:
        tasks = [t for t in SEQ for _ in range(E)]
        df[M.TASK_NAME] = tasks
        df[M.TASK_INDEX] = [k for k in range(len(SEQ)) for _ in range(E)]
        df[M.TASK_VISIT] = [0, 0, 0, 0, 0, 0, 1, 1, 1]
        df[M.RETURN_SHAPED] = df[M.RETURN]
    if pure is not None:
        df[M.WINDOW_PURE] = pure
    if episodes_cost is not None:
        df[M.EPISODES_COST] = episodes_cost
    if episodes_ret is not None:
        df[M.EPISODES_RETURN] = episodes_ret
    for col, vals in (evals or {}).items():
        df[col] = vals
    return df
