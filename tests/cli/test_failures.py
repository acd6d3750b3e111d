"""The command line as careless users, crashes and bad inputs meet it: one-line errors naming the
problem and the file (exit status 2, traceback only with --debug), clean stops on signals."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from safecl import columns as C
from safecl import cli
from safecl.config import profile_config
from safecl.runfolder import run_status
from safecl.training.train import train

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--profile", "smoke", "--algo", "ppo", "--set", "tasks=nominal,back", "--no-progress"]


def run_cli(argv, capsys) -> tuple[int, str, str]:
    """``safecl ARGV`` in this process: (exit status, stdout, stderr)."""
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, *needles: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_a_module_in_safecl_import_that_cannot_be_imported_is_one_line(tmp_path, capsys,
                                                                        monkeypatch):
    monkeypatch.setenv("SAFECL_IMPORT", "safecl.study, no_such_robots_module")
    code, _, err = run_cli(["train", *SMALL, "--out", str(tmp_path / "r")], capsys)
    assert_one_line_error(code, err, "$SAFECL_IMPORT", "'no_such_robots_module'")
    assert not (tmp_path / "r").exists()


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    train(profile_config("smoke", algo="ppo", tasks=("nominal", "back")), out, progress_bar=False)
    return out


# --- bad values, before any folder exists -------------------------------------------------------


@pytest.mark.parametrize("setting, needle", [
    ("actor_lr=Infinity", "'actor_lr': must be a finite number"),
    ("critic_lr=NaN", "'critic_lr': must be a finite number"),
    ("hidden_sizes=100000,64", "'hidden_sizes': at most 8 integer layer widths of at most 4096"),
    ("num_envs=100000", "'num_envs'"),
])
def test_out_of_range_values_fail_before_a_folder_is_made(tmp_path, capsys, setting, needle):
    code, _, err = run_cli(["train", *SMALL, "--set", setting, "--out", str(tmp_path / "r")], capsys)
    assert_one_line_error(code, err, needle)
    assert not (tmp_path / "r").exists()


def test_an_unknown_set_field_names_the_closest_and_every_valid_field(tmp_path, capsys):
    from dataclasses import fields

    from safecl.config import TrainConfig

    code, _, err = run_cli(["train", *SMALL, "--set", "ewc_lamda=3", "--out", str(tmp_path / "r")], capsys)
    assert_one_line_error(code, err, "unknown config field 'ewc_lamda' (did you mean 'ewc_lambda'?)")
    listed = err.split("valid fields: ", 1)[1].strip().split(", ")
    assert listed == sorted(f.name for f in fields(TrainConfig))  # all of them, none cut off
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("argv, needle", [
    (["compare", "results", "--metirc", "cost"], "unrecognized arguments: --metirc (did you mean '--metric'?)"),
    (["comapre", "results"], "invalid choice: 'comapre'"),
    (["compare", "results", "--format", "jsn"], "(did you mean 'json'?)"),
])
def test_a_mistyped_option_or_choice_suggests_the_right_one(capsys, argv, needle):
    code, _, err = run_cli(argv, capsys)
    assert code == 2 and needle in err and "Traceback" not in err, err
    if "comapre" in needle:
        assert "(did you mean 'compare'?)" in err


def test_grid_status_prints_a_dash_where_nothing_was_timed(tmp_path, capsys):
    code, out, _ = run_cli(["grid", "--profile", "smoke", "--robots", "halfcheetah", "--algos", "ppo,cpo",
                            "--lambda-study", "no", "--results", str(tmp_path), "--status"], capsys)
    assert code in (None, 0)
    rows = [line.split() for line in out.splitlines() if "halfcheetah/" in line]
    assert len(rows) == 2 and all(row[-1] == "-" for row in rows)
    assert "NaN" not in out and "nan" not in out


def test_resume_of_a_missing_folder_says_so(tmp_path, capsys):
    code, _, err = run_cli(["train", *SMALL, "--resume", "--out", str(tmp_path / "nope")], capsys)
    assert_one_line_error(code, err, "nope does not exist", "nothing to resume")
    assert not (tmp_path / "nope").exists()


def test_bad_out_paths(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    code, _, err = run_cli(["train", *SMALL, "--out", str(tmp_path / "afile")], capsys)
    assert_one_line_error(code, err, "afile is a file, not a run folder")
    code, _, err = run_cli(["train", *SMALL, "--out", "", "--overwrite"], capsys)
    assert_one_line_error(code, err, "--out is empty")


# --- OS errors and corrupt files ----------------------------------------------------------------


@pytest.mark.parametrize("error, text", [(errno.EROFS, "Read-only file system"),
                                         (errno.ENOSPC, "No space left on device")])
@pytest.mark.slow
def test_os_errors_are_one_line_naming_the_file(tmp_path, capsys, monkeypatch, error, text):
    """Root ignores permissions, so the OS error is injected where the folder is first written."""
    import safecl.runfolder.files as rf

    real = rf.atomic_write_bytes

    def failing(path, data):
        raise OSError(error, os.strerror(error), str(path) + ".tmp")

    monkeypatch.setattr(rf, "atomic_write_bytes", failing)
    code, _, err = run_cli(["train", *SMALL, "--out", str(tmp_path / "r")], capsys)
    assert_one_line_error(code, err, text, "config.json.tmp")
    monkeypatch.setattr(rf, "atomic_write_bytes", real)
    code, _, err = run_cli(["train", *SMALL, "--out", str(tmp_path / "r"), "--debug"], capsys)
    assert code == 0  # the half-made folder is not stuck


@pytest.mark.parametrize("name, content, needle", [
    ("checkpoints/last.pt", b"garbage", "last.pt: cannot be read as a checkpoint"),
    ("config.json", b"{not json", "config.json: is not valid JSON"),
    ("status.json", b"[1, 2]", "status.json: does not hold a JSON object"),
])
def test_corrupt_files_are_named(finished_run, tmp_path, capsys, name, content, needle):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    (run / name).write_bytes(content)
    if name == "status.json":
        (run / "checkpoints" / "last.pt").unlink()  # nothing to rebuild it from
    code, _, err = run_cli(["train", *SMALL, "--resume", "--out", str(run)], capsys)
    assert_one_line_error(code, err, needle)


def test_corrupt_progress_is_named_by_metrics(tmp_path, capsys):
    (tmp_path / "progress.csv").write_bytes(b"\x00\xff\xfe garbage")
    code, _, err = run_cli(["metrics", str(tmp_path / "progress.csv")], capsys)
    assert_one_line_error(code, err, "progress.csv")


def test_debug_shows_the_traceback(tmp_path, capsys):
    code, _, err = run_cli(["train", *SMALL, "--resume", "--out", str(tmp_path / "x"), "--debug"], capsys)
    assert code == 2 and "Traceback" in err and err.strip().splitlines()[-1].startswith("safecl train: error:")


def test_non_finite_loss_on_the_plain_path_is_one_line_and_marks_the_run_failed(tmp_path, capsys):
    out = tmp_path / "nan"
    code, _, err = run_cli(["train", *SMALL, "--set", "actor_lr=1e10", "--out", str(out)], capsys)
    assert_one_line_error(code, err, "non-finite values in epoch", "the run stopped")
    assert "tensor(" not in err and run_status(out)["state"] == "failed"


def test_ctrl_c_during_start_up_is_one_line(tmp_path, capsys, monkeypatch):
    import safecl.training.train

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(safecl.training.train, "make_vec_env", interrupted)
    code, _, err = run_cli(["train", *SMALL, "--out", str(tmp_path / "r")], capsys)
    assert code == 130 and err.strip() == "safecl train: interrupted"
    code, _, _ = run_cli(["train", *SMALL, "--out", str(tmp_path / "r"), "--resume"], capsys)
    assert code == 130  # the folder it left resumes (here: is interrupted again the same way)


@pytest.mark.slow
def test_a_stop_requested_before_the_first_epoch_saves_nothing_and_resumes(tmp_path):
    cfg = profile_config("smoke", algo="ppo", tasks=("nominal", "back"))
    result = train(cfg, tmp_path / "r", progress_bar=False, should_stop=lambda: True)
    assert result.epochs == 0 and not result.finished
    assert train(cfg, tmp_path / "r", resume=True, progress_bar=False).finished


def test_bench_json_to_an_unwritable_path_fails_before_the_benchmark(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    start = time.perf_counter()
    code, out, err = run_cli(["bench", "--profile", "smoke", "--json", str(tmp_path / "afile" / "b.json")],
                             capsys)
    assert_one_line_error(code, err, "afile")
    assert "safecl bench:" not in out and time.perf_counter() - start < 5


# --- signals ------------------------------------------------------------------------------------


def _train_until(tmp_path, extra, rows, stdout=subprocess.PIPE):
    """Start `safecl train` on ``tmp_path/r`` in the background and wait (at most 120 s) until its
    log holds ``rows`` lines: (command, environment, process, log)."""
    cmd = [sys.executable, "-m", "safecl.cli", "train", *SMALL, *extra, "--out", str(tmp_path / "r")]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, stdout=stdout, stderr=subprocess.PIPE, text=True, env=env)
    log = tmp_path / "r" / "progress.csv"
    deadline = time.time() + 120
    while time.time() < deadline and not (log.exists() and len(log.read_text().splitlines()) >= rows):
        time.sleep(0.05)
    return cmd, env, proc, log


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_checkpoints_at_the_next_epoch_and_resume_matches(tmp_path, sig):
    extra = ["--set", "steps_per_task=2400", "--set", "checkpoint_every=100"]
    cmd, env, proc, log = _train_until(tmp_path, extra, rows=3)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, err
    assert f"stopped by {signal.Signals(sig).name}" in err and "Traceback" not in err
    status = run_status(tmp_path / "r")
    rows = len(pd.read_csv(log))
    assert 2 <= status["epoch"] == rows < 12  # checkpointed at the stop, not 100 epochs later
    assert subprocess.run([*cmd, "--resume"], env=env, capture_output=True).returncode == 0
    cfg = profile_config("smoke", algo="ppo", tasks=("nominal", "back"), steps_per_task=2400,
                         checkpoint_every=100)
    train(cfg, tmp_path / "ref", progress_bar=False)
    keep = [c for c in pd.read_csv(log).columns if not c.startswith("Time/")]
    pd.testing.assert_frame_equal(pd.read_csv(log)[keep], pd.read_csv(tmp_path / "ref" / "progress.csv")[keep])


@pytest.mark.slow
def test_two_writers_on_one_run_the_second_is_refused(tmp_path):
    """A `train` in progress, then `train --resume` and `--overwrite` on the same folder.

    The first run is far longer than the test needs (it must still hold the lock when the second
    command has imported torch, however fast the machine), so the test stops it with SIGTERM and
    checks that its log is intact."""
    cmd, env, first, log = _train_until(tmp_path, ["--set", "steps_per_task=400000"], rows=2,
                                        stdout=subprocess.DEVNULL)
    try:
        for flag in ("--resume", "--overwrite"):
            second = subprocess.run([*cmd, flag], env=env, capture_output=True, text=True, timeout=120)
            assert first.poll() is None, "the first run ended before the second was refused"
            assert second.returncode == 2 and f"pid {first.pid}" in second.stderr, second.stderr
    finally:
        first.send_signal(signal.SIGTERM)
        code = first.wait(timeout=300)
    assert code == 128 + signal.SIGTERM, first.stderr.read()
    epochs = pd.read_csv(log)[C.EPOCH].tolist()
    assert epochs == list(range(1, len(epochs) + 1)) and len(epochs) >= 1
