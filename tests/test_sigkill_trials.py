"""The always-on slice of benchmarks/sigkill_trials.py: a run SIGKILLed twice at random points
(one of them while a checkpoint is written), resumed, has the uninterrupted log."""

from __future__ import annotations

import importlib.util
import random
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "sigkill_trials.py"


def load_trials():
    spec = importlib.util.spec_from_file_location("sigkill_trials", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks itself up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_two_sigkills_then_resume_gives_the_uninterrupted_log(tmp_path):
    trials = load_trials()
    reference = trials.reference_run("cpo-ewc", "fast", tmp_path)
    rng = random.Random(13)
    trials.KINDS = ("ckpt", "rows")  # the points a resume has to get right, not start-up
    trial = trials.run_trial(0, "cpo-ewc", "fast", tmp_path, reference, rng, kills=2)
    assert trial.resume_rc == 0, trial.note
    assert trial.identical, trial
    assert any(not kind.endswith("(ended)") for kind in trial.kinds), trial
