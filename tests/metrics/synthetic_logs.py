"""Small hand-computable logs for the metrics tests: 3 visits (nominal, back, nominal) of 3 epochs."""

from __future__ import annotations

import numpy as np
import pandas as pd

from safecl import columns as C
from safecl import metrics as M


SEQ = ("nominal", "back", "nominal")


E = 3


RET = [1.0, 2.0, 10.0, 5.0, 6.0, 7.0, 3.0, 8.0, 12.0]


COSTS = [0.0, 0.0, 4.0, 1.0, 1.0, 1.0, 9.0, 7.0, 5.0]


def make_log(ret=RET, cost=COSTS, *, ours=False, pure=None, ep_len=1000.0, steps_per_epoch=20_000,
             evals=None, episodes_cost=None, episodes_ret=None):
    n = len(ret)
    df = pd.DataFrame({
        C.RETURN: ret,
        C.COST: cost,
        C.EP_LEN: [ep_len] * n,
        C.EPOCH: np.arange(1, n + 1),
        C.TOTAL_STEPS: np.arange(1, n + 1) * steps_per_epoch,
    })
    if ours:
        tasks = [t for t in SEQ for _ in range(E)]
        df[C.TASK_NAME] = tasks
        df[C.TASK_INDEX] = [k for k in range(len(SEQ)) for _ in range(E)]
        df[C.TASK_VISIT] = [0, 0, 0, 0, 0, 0, 1, 1, 1]
        df[C.RETURN_SHAPED] = df[C.RETURN]
    if pure is not None:
        df[C.WINDOW_PURE] = pure
    if episodes_cost is not None:
        df[C.EPISODES_COST] = episodes_cost
    if episodes_ret is not None:
        df[C.EPISODES_RETURN] = episodes_ret
    for col, vals in (evals or {}).items():
        df[col] = vals
    return df
