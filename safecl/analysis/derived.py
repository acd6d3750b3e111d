"""Results derived from a run folder by evaluations too slow for a book build, kept beside the runs.

An analysis that steps environments per run (the forgetting decomposition, the private-normaliser
replay) computes once and keeps its frame as ``<results>/derived/<kind>/<the run's path below
results>.csv``, committed with the runs; the chapters read it back and never evaluate.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import pandas as pd


def derived_path(results: str | Path, kind: str, run_dir: str | Path) -> Path:
    """Where ``kind``'s frame of ``run_dir`` (a folder under ``results``) is kept."""
    results, run_dir = Path(results), Path(run_dir)
    return results / "derived" / kind / run_dir.relative_to(results).with_suffix(".csv")


def cached_frame(results: str | Path, kind: str, run_dir: str | Path,
                 compute: Callable[[], pd.DataFrame] | None = None) -> pd.DataFrame | None:
    """``kind``'s frame of ``run_dir`` from its CSV; where the CSV is missing, ``compute()``
    written first (atomically: a temporary file, then a rename) if given, else None."""
    path = derived_path(results, kind, run_dir)
    if path.exists():
        return pd.read_csv(path)
    if compute is None:
        return None
    frame = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    frame.to_csv(tmp, index=False)
    tmp.replace(path)
    return frame
