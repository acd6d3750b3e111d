"""Shared test fixtures: where the authors' published logs are, and a headless matplotlib."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


def _published_logs_dir() -> Path:
    env = os.environ.get("SAFECL_REFERENCE_DIR")
    if env:
        base = Path(env)
        # accept either the reference folder or the published-logs folder itself
        return base / "published-logs" if (base / "published-logs").is_dir() else base
    return Path(__file__).parents[1].parent / "shared" / "reference" / "published-logs"


@pytest.fixture(scope="session")
def published_logs() -> Path:
    """Folder of the authors' published progress logs; the test is skipped when it is absent."""
    path = _published_logs_dir()
    if not (path / "cheetah_cpo_seed0.csv").is_file():
        pytest.skip(f"published logs not found at {path} (set SAFECL_REFERENCE_DIR)")
    return path


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory):
    """A smoke-scale HalfCheetah run (3 visits of 2 epochs, seconds) with its policy snapshots."""
    from safecl.config import profile_config
    from safecl.train import train

    cfg = profile_config("smoke", robot="halfcheetah", algo="ppo-lag")
    out = tmp_path_factory.mktemp("trained") / "run"
    train(cfg, out, progress_bar=False)
    return cfg, out
