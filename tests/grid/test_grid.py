"""Study grids: specs and their cache folders, the local backend under parallelism, interrupts."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from safecl import columns as C
from safecl.grid.backends import run_grid
from safecl.grid.specs import lambda_specs, parse_seeds, study_specs
from safecl.study import PAPER_LAMBDAS
from safecl.runfolder import FolderLock
from safecl.runfolder import run_status
from safecl.training.train import train


def deterministic_part(folder: Path) -> pd.DataFrame:
    df = pd.read_csv(folder / "progress.csv")
    return df[[c for c in df.columns if not c.startswith("Time/")]]


def test_specs_expand_the_grid_with_stable_distinct_folders(tmp_path):
    specs = study_specs("paper")
    assert len(specs) == 2 * 3 * 5  # the paper's three agents at paper scale
    assert len(study_specs("quick")) == 2 * 6 * 2  # the extra agents too at the small scale
    assert len({s.folder(tmp_path) for s in specs}) == len(specs)
    again = study_specs("paper")
    assert [s.folder(tmp_path) for s in specs] == [s.folder(tmp_path) for s in again]
    paper_cheetah = [s for s in specs if s.name == "halfcheetah/safe-ewc/seed3"][0]
    assert paper_cheetah.config.total_steps == 8_000_000 and paper_cheetah.config.seed == 3
    lam = lambda_specs("paper")
    assert [s.config.ewc_lambda for s in lam] == list(PAPER_LAMBDAS)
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


def test_runs_that_differ_only_in_seed_are_packed_into_seed_batches():
    from safecl.grid.driver import seed_batches

    specs = study_specs("smoke", robots=("halfcheetah",), algos=("ppo-ewc", "cpo"), seeds=(0, 1, 2),
                        compute_backend="fast")
    names = [f"{s.config.algo}/{s.config.seed}" for s in specs]
    assert names == ["ppo-ewc/0", "ppo-ewc/1", "ppo-ewc/2", "cpo/0", "cpo/1", "cpo/2"]
    assert seed_batches(specs, range(6), 2) == [(0, 1), (2,), (3,), (4,), (5,)]  # CPO is not batched
    assert seed_batches(specs, [0, 2, 4], 8) == [(0, 2), (4,)]
    assert seed_batches(specs, range(6), 1) == [(i,) for i in range(6)]
    plain = study_specs("smoke", robots=("halfcheetah",), algos=("ppo",), seeds=(0, 1), compute_backend="plain")
    assert seed_batches(plain, range(2), 4) == [(0,), (1,)]


@pytest.mark.slow
def test_a_grid_of_seed_batches_equals_its_runs_trained_one_by_one(tmp_path):
    specs = study_specs("smoke", robots=("halfcheetah",), algos=("ppo-lag", "cpo"), seeds=(0, 1),
                        compute_backend="fast", tasks=("nominal", "back"))
    outcomes = run_grid(specs, tmp_path / "grid", max_parallel=2, report=None, seeds_per_process=2)
    assert [o.state for o in outcomes] == ["finished"] * 4
    from safecl.runfolder import run_sittings

    for spec in specs:
        batched = [s.get("seed_batch") for s in run_sittings(spec.folder(tmp_path / "grid"))]
        assert batched == ([[0, 1]] if spec.config.algo == "ppo-lag" else [None])
        train(spec.config, tmp_path / "apart" / spec.name, progress_bar=False)
        pd.testing.assert_frame_equal(deterministic_part(spec.folder(tmp_path / "grid")),
                                      deterministic_part(tmp_path / "apart" / spec.name))


# --- one driver, dead workers, no orphans -------------------------------------------------------


def test_a_worker_that_dies_without_a_word_is_reported_not_raised():
    from safecl.grid.local_backend import _collect

    class DeadProcess:
        exitcode = -signal.SIGKILL

    class ClosedPipe:
        closed = False

        def poll(self):
            return True  # EOF reads as "ready"

        def recv(self):
            raise EOFError

        def close(self):
            self.closed = True

    (state, message), = _collect(DeadProcess(), ClosedPipe(), interrupted=False, runs=1)
    assert state == "failed" and "killed by SIGKILL" in message
    # a batch of seeds: every run of the job gets the outcome
    assert [o[0] for o in _collect(DeadProcess(), ClosedPipe(), interrupted=True, runs=3)] == ["stopped"] * 3


def test_a_second_driver_on_one_results_folder_is_refused(tmp_path, capsys):
    from safecl.cli import main
    from safecl.runfolder import GRID_LOCK_NAME, FolderLock, RunBusyError

    with FolderLock(tmp_path, GRID_LOCK_NAME):
        with pytest.raises(RunBusyError, match="in use by another process"):
            run_grid(small_specs(), tmp_path, report=None)
        with pytest.raises(SystemExit) as exc:
            main(["grid", "--profile", "smoke", "--robots", "halfcheetah", "--algos", "ppo",
                  "--lambda-study", "no", "--results", str(tmp_path)])
    assert exc.value.code == 2 and "in use by another process" in capsys.readouterr().err
    assert not (tmp_path / "study").exists()


LONGER = 2400
"""steps_per_task of the grids below: 18 smoke epochs per run, time to act while they train."""


def _grid_cmd(results: Path, algos: str, parallel: int, steps: int = LONGER) -> list[str]:
    return [sys.executable, "-m", "safecl.cli", "grid", "--profile", "smoke", "--robots", "halfcheetah",
            "--algos", algos, "--lambda-study", "no", "--results", str(results),
            "--max-parallel", str(parallel), "--report-every", "1", "--set", f"steps_per_task={steps}"]


def _specs(algos):
    return study_specs("smoke", robots=("halfcheetah",), algos=algos, steps_per_task=LONGER)


def _wait_for_epoch(folder: Path, epoch: int, timeout: float = 180) -> int:
    """Wait until the run in ``folder`` has logged ``epoch`` rows; the pid of its writer."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        log = folder / "progress.csv"
        if log.exists() and len(log.read_text().splitlines()) > epoch:
            return int((folder / ".lock").read_text())
        time.sleep(0.05)
    raise AssertionError(f"no epoch {epoch} in {folder}")


def _gone(pid: int, timeout: float) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


@pytest.mark.slow
def test_a_killed_worker_is_reported_and_the_other_runs_go_on(tmp_path):
    results = tmp_path / "grid"
    cmd = _grid_cmd(results, "ppo-ewc,ppo-lag", 1)
    specs = _specs(("ppo-ewc", "ppo-lag"))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    worker = _wait_for_epoch(specs[0].folder(results), 2)
    os.kill(worker, signal.SIGKILL)
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=120)  # two drivers
    assert second.returncode == 2 and "in use by another process" in second.stderr
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 1 and "EOFError" not in out and "Traceback" not in out, out
    assert "killed by SIGKILL" in out and "1 failed" in out and "1 finished" in out
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0 and "1 cached" in rerun.stdout, rerun.stdout + rerun.stderr
    train(specs[0].config, tmp_path / "reference", progress_bar=False)  # the killed one resumed exactly
    pd.testing.assert_frame_equal(deterministic_part(specs[0].folder(results)),
                                  deterministic_part(tmp_path / "reference"))


@pytest.mark.slow
def test_workers_die_with_a_killed_driver(tmp_path):
    results = tmp_path / "grid"
    cmd = _grid_cmd(results, "ppo", 1)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    folder = _specs(("ppo",))[0].folder(results)
    worker = _wait_for_epoch(folder, 1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert _gone(worker, 60), "the worker outlived its driver"
    FolderLock(folder).acquire().release()  # nobody writes there any more
    assert run_status(folder)["epoch"] < LONGER // 400 * 3  # it stopped, a rerun resumes it


@pytest.mark.slow
def test_ctrl_c_while_workers_start_stops_cleanly(tmp_path):
    """The terminal's Ctrl-C reaches the driver and its starting workers together."""
    results = tmp_path / "grid"
    cmd = _grid_cmd(results, "ppo,cpo", 2, steps=800)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    first = proc.stdout.readline()
    assert "runs of the paper study, profile" in first
    time.sleep(0.3)  # the workers' interpreters are starting
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=180)
    assert "Traceback" not in out and "EOFError" not in out, out
    assert proc.returncode == 0 and "stopped" in out, out
    for spec in study_specs("smoke", robots=("halfcheetah",), algos=("ppo", "cpo")):
        assert run_status(spec.folder(results))["state"] in ("missing", "running")


@pytest.mark.slow
def test_a_run_held_by_another_writer_is_reported_busy_and_left_alone(tmp_path):
    specs = study_specs("smoke", robots=("halfcheetah",), algos=("ppo",), tasks=("nominal",))
    folder = specs[0].folder(tmp_path)
    folder.mkdir(parents=True)
    with FolderLock(folder):
        outcomes = run_grid(specs, tmp_path, max_parallel=1, report=None)
    assert [o.state for o in outcomes] == ["busy"] and f"pid {os.getpid()}" in outcomes[0].message
    assert sorted(p.name for p in folder.iterdir()) == [".lock"]


def test_default_layout_fills_the_cores_one_process_per_run_unless_told():
    from safecl.grid.backends import default_layout

    assert default_layout(2) == (2, 1)  # measured faster than one run with processes=2
    assert default_layout(8) == (8, 1)
    assert default_layout(2, max_parallel=1) == (1, 2)  # one run at a time: it gets both cores
    assert default_layout(4, processes=2) == (2, 2)
    assert default_layout(32, max_parallel=1, max_processes=10) == (1, 10)  # capped at the envs
    assert default_layout(2, max_parallel=3) == (3, 1)
    assert default_layout(1) == (1, 1)


@pytest.mark.slow
def test_grid_status_counts_epochs_and_estimates_the_time_left_from_the_logs(tmp_path, capsys):
    from safecl.cli import main
    from safecl.grid.backends import grid_status

    specs = study_specs("smoke", robots=("halfcheetah",), algos=("ppo", "ppo-ewc", "cpo"))
    total = specs[0].config.total_epochs
    train(specs[0].config, specs[0].folder(tmp_path), progress_bar=False)  # finished
    train(specs[1].config, specs[1].folder(tmp_path), progress_bar=False, stop_after_epochs=2)
    for spec in specs[:2]:  # pretend every epoch took 3 s, so the estimate can be checked
        path = spec.folder(tmp_path) / "progress.csv"
        df = pd.read_csv(path)
        df[C.TIME_TOTAL] = 3.0
        df.to_csv(path, index=False)
    table, summary = grid_status(specs, tmp_path, parallel=2)
    assert list(table["state"]) == ["finished", "partial", "missing"]
    assert list(table["epochs"]) == [total, 2, 0]
    left_s = ((total - 2) + total) * 3.0 / 2
    assert f"1/3 runs finished, {total + 2}/{3 * total} epochs done" in summary
    assert f"{left_s / 3600:.1f} h" in summary
    assert main(["grid", "--profile", "smoke", "--robots", "halfcheetah", "--algos", "ppo,ppo-ewc,cpo",
                 "--lambda-study", "no", "--results", str(tmp_path), "--status"]) in (None, 0)
    out = capsys.readouterr().out
    assert "halfcheetah/ppo-ewc/seed0" in out and "partial" in out and "1/3 runs finished" in out
    assert not specs[2].folder(tmp_path).exists()  # --status ran nothing


def test_run_order_finishes_a_robot_and_its_lambda_study_before_the_next_robot():
    from safecl.grid.specs import run_order

    specs = study_specs("paper", robots=("ant", "halfcheetah")) + lambda_specs("paper")
    ordered = run_order(specs)
    assert sorted(s.name for s in ordered) == sorted(s.name for s in specs)
    groups = [(s.config.robot, s.group) for s in ordered]
    assert groups == ([("halfcheetah", "study")] * 15 + [("halfcheetah", "lambda")] * 6
                      + [("ant", "study")] * 15)
    cheetah = [s.name for s in ordered if s.config.robot == "halfcheetah" and s.group == "study"]
    assert cheetah == [s.name for s in specs if s.config.robot == "halfcheetah" and s.group == "study"]
