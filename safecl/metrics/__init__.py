"""The paper's metrics from per-epoch training logs (being split into modules by concern)."""

from safecl.metrics.runs import *  # noqa: F401,F403
from safecl.metrics.runs import _as_run  # noqa: F401
