"""Study grids: specs and their cache folders, the local backend under parallelism, interrupts."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from safecl.experiments.backends import run_grid
from safecl.experiments.grid import LAMBDAS, lambda_specs, parse_seeds, study_specs
from safecl.train import run_status, train


def deterministic_part(folder: Path) -> pd.DataFrame:
    df = pd.read_csv(folder / "progress.csv")
    return df[[c for c in df.columns if not c.startswith("Time/")]]


def test_specs_expand_the_grid_with_stable_distinct_folders(tmp_path):
    specs = study_specs("paper")
    assert len(specs) == 2 * 6 * 5
    assert len({s.folder(tmp_path) for s in specs}) == len(specs)
    again = study_specs("paper")
    assert [s.folder(tmp_path) for s in specs] == [s.folder(tmp_path) for s in again]
    paper_cheetah = [s for s in specs if s.name == "halfcheetah/safe-ewc/seed3"][0]
    assert paper_cheetah.config.total_steps == 8_000_000 and paper_cheetah.config.seed == 3
    lam = lambda_specs("paper")
    assert [s.config.ewc_lambda for s in lam] == list(LAMBDAS)
    assert all(s.config.tasks == ("nominal", "back") and s.config.eval_every == 1 for s in lam)
    assert all(s.folder(tmp_path).parts[-4] == "lambda" for s in lam)


def test_bad_grid_inputs_name_the_choices():
    with pytest.raises(ValueError, match="unknown robot 'hopper'"):
        study_specs("smoke", robots=["hopper"])
    with pytest.raises(ValueError, match="unknown algorithm 'sac'"):
        study_specs("smoke", algos=["sac"])
    with pytest.raises(ValueError, match="unknown profile"):
        study_specs("huge")
    assert parse_seeds("0-2,5") == (0, 1, 2, 5)
    for bad in ("", "a", "3-1", "-1"):
        with pytest.raises(ValueError, match="malformed seeds"):
            parse_seeds(bad)
    with pytest.raises(ValueError, match="unknown backend"):
        run_grid([], "x", backend="slurm")


def small_specs():
    return study_specs("smoke", robots=("halfcheetah",), algos=("ppo-ewc", "cpo", "ppo-lag"),
                       tasks=("nominal", "back"))


@pytest.mark.slow
def test_parallel_local_grid_equals_one_by_one_and_skips_finished(tmp_path):
    specs = small_specs()
    outcomes = run_grid(specs, tmp_path / "parallel", max_parallel=3, report=None)
    assert [o.state for o in outcomes] == ["finished"] * 3
    for spec in specs:
        train(spec.config, tmp_path / "serial" / spec.name, progress_bar=False)
        pd.testing.assert_frame_equal(deterministic_part(spec.folder(tmp_path / "parallel")),
                                      deterministic_part(tmp_path / "serial" / spec.name))
    again = run_grid(specs, tmp_path / "parallel", max_parallel=3, report=None)
    assert [o.state for o in again] == ["cached"] * 3


@pytest.mark.slow
def test_sigterm_to_the_driver_then_rerun_equals_an_uninterrupted_grid(tmp_path):
    results = tmp_path / "grid"
    cmd = [sys.executable, "-m", "safecl.cli", "grid", "--profile", "smoke", "--robots", "halfcheetah",
           "--algos", "ppo-ewc,ppo-lag", "--lambda-study", "no", "--results", str(results),
           "--max-parallel", "2", "--report-every", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    specs = study_specs("smoke", robots=("halfcheetah",), algos=("ppo-ewc", "ppo-lag"))
    deadline = time.time() + 180
    while time.time() < deadline:
        if any(run_status(s.folder(results)).get("epoch", 0) >= 2 for s in specs):
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    epochs = [run_status(s.folder(results)).get("epoch", 0) for s in specs]
    assert any(e < s.config.total_epochs for e, s in zip(epochs, specs)), out
    assert "stopped" in out
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    for spec in specs:
        train(spec.config, tmp_path / "reference" / spec.name, progress_bar=False)
        pd.testing.assert_frame_equal(deterministic_part(spec.folder(results)),
                                      deterministic_part(tmp_path / "reference" / spec.name))
