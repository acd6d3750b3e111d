"""TensorBoard events mirror progress.csv, also across a stop, a crash and a resume."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from safecl import columns as C
from safecl.config import profile_config
from safecl.identity import config_hash
from safecl.training.train import train

pytest.importorskip("tensorboard")
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402


def _scalars(run_dir, tag):
    acc = EventAccumulator(str(run_dir / "tensorboard"), size_guidance={"scalars": 0})
    acc.Reload()
    return [(e.step, e.value) for e in acc.Scalars(tag)]


def test_config_field_does_not_change_the_run_identity():
    base = profile_config("smoke")
    assert config_hash(base.replace(tensorboard=True)) == config_hash(base)
    with pytest.raises(ValueError, match="tensorboard"):
        base.replace(tensorboard="yes")


def test_resumed_run_continues_its_curves_without_gaps_or_repeats(tmp_path):
    cfg = profile_config("smoke", algo="ppo", tensorboard=True)
    out = tmp_path / "run"
    train(cfg, out, progress_bar=False, stop_after_epochs=3)
    # a crash after the checkpoint: events and rows of epoch 4 exist, the checkpoint is epoch 3
    from safecl.training.tblog import TensorBoardLog

    df = pd.read_csv(out / "progress.csv")
    tb = TensorBoardLog.__new__(TensorBoardLog)
    from torch.utils.tensorboard import SummaryWriter

    tb.writer = SummaryWriter(log_dir=str(out / "tensorboard"))
    tb.append({C.TOTAL_STEPS: 1600, C.RETURN: 12345.0})
    tb.close()
    train(cfg, out, resume=True, progress_bar=False)
    df = pd.read_csv(out / "progress.csv")
    events = _scalars(out, C.RETURN)
    steps = [s for s, _ in events]
    assert steps == df[C.TOTAL_STEPS].tolist() == [400 * k for k in range(1, 7)]
    np.testing.assert_allclose([v for _, v in events], df[C.RETURN], rtol=1e-6)
    # evaluation columns appear only where they were computed
    assert [s for s, _ in _scalars(out, "Eval/back/EpRet")] == [800, 1600, 2400]


def test_a_run_started_without_tensorboard_resumes_with_it(tmp_path):
    """tensorboard adds outputs, not maths: switching it on for a resume is not another run."""
    cfg = profile_config("smoke", algo="ppo")
    out = tmp_path / "run"
    train(cfg, out, progress_bar=False, stop_after_epochs=2)
    assert train(cfg.replace(tensorboard=True), out, resume=True, progress_bar=False).finished
    df = pd.read_csv(out / "progress.csv")
    # the events are rebuilt from progress.csv: the epochs before the resume are there too
    assert [s for s, _ in _scalars(out, C.RETURN)] == df[C.TOTAL_STEPS].tolist()
