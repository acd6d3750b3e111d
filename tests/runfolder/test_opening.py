"""Run folders that cannot be corrupted: the lock, --overwrite, verified resume, stuck states,
and the migration of folders written before checkpoints were checksummed (safecl.runfolder)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from safecl import columns as C
from safecl.config import profile_config
from safecl.identity import config_hash
from safecl.runfolder import (
    CorruptFileError,
    FolderLock,
    ProgressLog,
    RunBusyError,
    RunFolderError,
    is_finished_run,
    read_checkpoint,
    run_status,
    split_log,
)
from safecl.training.train import train

ROOT = Path(__file__).resolve().parents[2]


def deterministic_part(path: Path) -> pd.DataFrame:
    df = pd.read_csv(path / "progress.csv")
    return df[[c for c in df.columns if not c.startswith("Time/")]]


def small_config(**changes):
    """4 epochs of PPO, a checkpoint after each: a resume can start anywhere."""
    return profile_config("smoke", algo="ppo", tasks=("nominal", "back"), **changes)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of :func:`small_config`."""
    out = tmp_path_factory.mktemp("ref") / "full"
    train(small_config(), out, progress_bar=False)
    return out


@pytest.fixture
def half_run(tmp_path):
    """The same run stopped after 2 of its 4 epochs."""
    out = tmp_path / "half"
    train(small_config(), out, progress_bar=False, stop_after_epochs=2)
    return out


# --- one writer ---------------------------------------------------------------------------------


def test_a_second_writer_is_refused_while_the_first_holds_the_folder(half_run):
    with FolderLock(half_run):
        for kwargs in ({"resume": True}, {"overwrite": True}, {}):
            with pytest.raises(RunBusyError, match=f"in use by another process \\(pid {os.getpid()}\\)"):
                train(small_config(), half_run, progress_bar=False, **kwargs)
    assert run_status(half_run)["epoch"] == 2  # nothing was touched
    assert train(small_config(), half_run, resume=True, progress_bar=False).finished  # lock released


def test_the_lock_dies_with_its_holder(tmp_path):
    """A SIGKILLed holder leaves no stale lock: the next writer gets it at once."""
    code = ("import sys, time; from safecl.runfolder import FolderLock; "
            "FolderLock(sys.argv[1]).acquire(); print('held', flush=True); time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(RunBusyError, match=f"pid {proc.pid}"):
            FolderLock(tmp_path).acquire()
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        FolderLock(tmp_path).acquire().release()
    finally:
        proc.kill()
        proc.wait()


# --- --overwrite deletes runs only -------------------------------------------------------------


@pytest.mark.parametrize("stray", ["progress.csv", "config.json"])
def test_overwrite_refuses_a_folder_that_is_not_a_run(tmp_path, stray):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / stray).write_text("my own file\n")
    (folder / "thesis.tex").write_text("precious")
    with pytest.raises(RunFolderError, match="not a run folder"):
        train(small_config(), folder, overwrite=True, progress_bar=False)
    assert (folder / "thesis.tex").read_text() == "precious" and (folder / stray).exists()


def test_overwrite_refuses_a_run_holding_other_files_and_the_working_directory(half_run, monkeypatch):
    (half_run / "notes.txt").write_text("mine")
    with pytest.raises(RunFolderError, match=r"not part of a run \(notes.txt\)"):
        train(small_config(), half_run, overwrite=True, progress_bar=False)
    (half_run / "notes.txt").unlink()
    monkeypatch.chdir(half_run / "checkpoints")
    with pytest.raises(RunFolderError, match="working directory or one of its parents"):
        train(small_config(), half_run, overwrite=True, progress_bar=False)
    with pytest.raises(RunFolderError, match="path is empty"):
        train(small_config(), "", overwrite=True, progress_bar=False)
    assert (half_run / "checkpoints" / "last.pt").exists()
    monkeypatch.chdir(half_run.parent)
    assert train(small_config(), half_run, overwrite=True, progress_bar=False).finished


# --- resume verifies ----------------------------------------------------------------------------


def test_resume_refuses_a_checkpoint_of_another_run(tmp_path, half_run):
    other = tmp_path / "seed1"
    train(small_config(seed=1), other, progress_bar=False, stop_after_epochs=2)
    shutil.copy(other / "checkpoints" / "last.pt", half_run / "checkpoints" / "last.pt")
    with pytest.raises(RunFolderError, match="last.pt belongs to another run"):
        train(small_config(), half_run, resume=True, progress_bar=False)


def test_resume_refuses_a_damaged_checkpoint_naming_it(half_run):
    path = half_run / "checkpoints" / "last.pt"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte inside the payload
    path.write_bytes(bytes(data))
    with pytest.raises(CorruptFileError, match=r"last.pt: (fails its checksum|cannot be read)"):
        train(small_config(), half_run, resume=True, progress_bar=False)
    path.write_bytes(b"not a checkpoint")
    with pytest.raises(CorruptFileError, match="last.pt: cannot be read as a checkpoint"):
        train(small_config(), half_run, resume=True, progress_bar=False)


def test_resume_refuses_an_edited_config_even_with_a_matching_set(half_run):
    doc = json.loads((half_run / "config.json").read_text())
    doc["actor_lr"] = 1e-3
    (half_run / "config.json").write_text(json.dumps(doc))
    with pytest.raises(CorruptFileError, match="config.json: was edited after the run started"):
        train(small_config(actor_lr=1e-3), half_run, resume=True, progress_bar=False)
    # the hash edited to match too: the checkpoint still says otherwise
    doc["config_hash"] = config_hash(small_config(actor_lr=1e-3))
    (half_run / "config.json").write_text(json.dumps(doc))
    with pytest.raises(RunFolderError, match="belongs to another run"):
        train(small_config(actor_lr=1e-3), half_run, resume=True, progress_bar=False)


@pytest.mark.parametrize("damage", ["lost rows", "deleted", "cut mid-row", "repeated rows"])
def test_a_damaged_log_is_restored_from_the_checkpoint(reference, half_run, damage, capsys):
    log = half_run / "progress.csv"
    lines = log.read_bytes().decode().splitlines(keepends=True)
    if damage == "lost rows":
        log.write_text("".join(lines[:2]))
    elif damage == "deleted":
        log.unlink()
    elif damage == "cut mid-row":
        log.write_text("".join(lines[:2]) + lines[2][:20])
    else:
        log.write_text("".join(lines[:2] + lines[1:]))
    assert train(small_config(), half_run, resume=True, progress_bar=False).finished
    assert "restored its rows from the checkpoint" in capsys.readouterr().err
    pd.testing.assert_frame_equal(deterministic_part(reference), deterministic_part(half_run))


def test_a_finished_run_with_lost_rows_is_repaired_not_reported_finished(reference, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(reference, run)
    (run / "progress.csv").write_text("".join(
        (run / "progress.csv").read_bytes().decode().splitlines(keepends=True)[:3]))
    assert not is_finished_run(run)  # the grid does not count it as cached
    assert train(small_config(), run, resume=True, progress_bar=False).finished
    assert is_finished_run(run) and (run / "progress.csv").read_bytes() == (reference / "progress.csv").read_bytes()


def test_status_ahead_of_the_checkpoint_is_refused(half_run):
    (half_run / "status.json").write_text(json.dumps({"state": "running", "epoch": 3, "total_epochs": 4}))
    with pytest.raises(RunFolderError, match="status.json says epoch 3 but the checkpoint is at epoch 2"):
        train(small_config(), half_run, resume=True, progress_bar=False)


def test_log_rows_are_fsynced(tmp_path, monkeypatch):
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    log = ProgressLog(tmp_path / "progress.csv")
    log.append({C.EPOCH: 1, "x": 0.5})
    log.append({C.EPOCH: 2, "x": 1.5})
    assert len(synced) == 2
    assert split_log(log.text()) == (log.text().splitlines(keepends=True), 2)


# --- stuck states -------------------------------------------------------------------------------


def test_a_folder_killed_while_being_created_starts_afresh(reference, tmp_path):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.json.tmp").write_text("{")  # e.g. the disk filled up while writing it
    assert train(small_config(), run, progress_bar=False).finished
    pd.testing.assert_frame_equal(deterministic_part(reference), deterministic_part(run))


def test_a_final_checkpoint_without_its_status_is_marked_finished(reference, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(reference, run)
    (run / "status.json").write_text(json.dumps({"state": "running", "epoch": 3, "total_epochs": 4}))
    assert not is_finished_run(run)
    with pytest.raises(RunFolderError, match="finished run"):  # plain train: no write, clear words
        train(small_config(), run, progress_bar=False)
    assert train(small_config(), run, resume=True, progress_bar=False).finished
    assert "marked finished" in capsys.readouterr().err
    assert run_status(run)["state"] == "finished" and is_finished_run(run)


def test_corrupt_status_is_rebuilt_from_the_checkpoint(reference, half_run):
    (half_run / "status.json").write_text("{\"state\": ")
    with pytest.raises(CorruptFileError, match="status.json: is not valid JSON"):
        run_status(half_run)
    assert train(small_config(), half_run, resume=True, progress_bar=False).finished
    pd.testing.assert_frame_equal(deterministic_part(reference), deterministic_part(half_run))


# --- folders written before this change ---------------------------------------------------------


def _make_legacy(run: Path) -> None:
    """Turn a run folder into what the code before format 2 wrote: a bare state, no log copy."""
    path = run / "checkpoints" / "last.pt"
    state = read_checkpoint(path).state
    del state["progress_csv"]
    torch.save(state, path)
    status = json.loads((run / "status.json").read_text())
    status.pop("format")
    (run / "status.json").write_text(json.dumps(status))


def test_a_legacy_run_in_progress_resumes_exactly_and_is_upgraded(reference, half_run, capsys):
    _make_legacy(half_run)
    assert read_checkpoint(half_run / "checkpoints" / "last.pt").format == 1
    assert train(small_config(), half_run, resume=True, progress_bar=False).finished
    assert "upgraded" in capsys.readouterr().err
    assert read_checkpoint(half_run / "checkpoints" / "last.pt").format == 2
    pd.testing.assert_frame_equal(deterministic_part(reference), deterministic_part(half_run))


def test_a_legacy_run_that_lost_rows_is_refused_with_the_way_out(half_run):
    _make_legacy(half_run)
    log = half_run / "progress.csv"
    log.write_text("".join(log.read_bytes().decode().splitlines(keepends=True)[:2]))
    with pytest.raises(RunFolderError, match="1 complete rows but the checkpoint is at epoch 2.*--overwrite"):
        train(small_config(), half_run, resume=True, progress_bar=False)


def test_committed_results_still_count_as_cached_and_are_not_rewritten(tmp_path):
    from safecl.grid.specs import study_specs

    source = ROOT / "results" / "quick"
    if not source.is_dir():
        pytest.skip("no committed results")
    copy = tmp_path / "quick"
    shutil.copytree(source, copy)
    specs = [s for s in study_specs("quick", robots=("halfcheetah",)) if s.folder(copy).is_dir()]
    assert specs
    for spec in specs:
        folder = spec.folder(copy)
        before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and p.name != ".lock"}
        assert is_finished_run(folder)
        assert train(spec.config, folder, resume=True, progress_bar=False).finished
        after = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and p.name != ".lock"}
        assert after == before


def test_a_log_of_garbage_is_restored_and_named_when_it_cannot_be(reference, half_run):
    (half_run / "progress.csv").write_bytes(b"\xff\xfe\x00garbage")
    assert train(small_config(), half_run, resume=True, progress_bar=False).finished
    pd.testing.assert_frame_equal(deterministic_part(reference), deterministic_part(half_run))
    _make_legacy_at(half_run)


def _make_legacy_at(run: Path) -> None:
    """A legacy checkpoint has no copy to restore from: the garbage log is named instead."""
    _make_legacy(run)
    (run / "status.json").write_text(json.dumps({"state": "running", "epoch": 4, "total_epochs": 4}))
    (run / "progress.csv").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(CorruptFileError, match="progress.csv: is not a text progress log"):
        train(small_config(), run, resume=True, progress_bar=False)


def test_a_run_killed_before_its_checkpoints_folder_resumes(reference, tmp_path, capsys):
    from safecl import cli

    run = tmp_path / "run"
    shutil.copytree(reference, run)
    for name in ("checkpoints", "progress.csv", "status.json"):
        shutil.rmtree(run / name) if name == "checkpoints" else (run / name).unlink()
    assert train(small_config(), run, resume=True, progress_bar=False).finished
    pd.testing.assert_frame_equal(deterministic_part(reference), deterministic_part(run))
    skeleton = tmp_path / "skeleton"
    (skeleton / "checkpoints").mkdir(parents=True)
    (skeleton / ".lock").write_text("123\n")
    argv = ["train", "--profile", "smoke", "--algo", "ppo", "--set", "tasks=nominal,back",
            "--no-progress", "--resume", "--out", str(skeleton)]
    assert cli.main(argv) == 0 and run_status(skeleton)["state"] == "finished"


def test_a_run_whose_config_json_is_damaged_can_still_be_overwritten(half_run):
    (half_run / "config.json").write_text("{garbage")
    with pytest.raises(CorruptFileError, match="config.json: is not valid JSON"):
        train(small_config(), half_run, resume=True, progress_bar=False)
    assert train(small_config(), half_run, overwrite=True, progress_bar=False).finished


def test_overwrite_accepts_a_runs_own_subfolders_only(half_run):
    (half_run / "policies").mkdir(exist_ok=True)  # the run wrote its snapshots there
    (half_run / "policies" / "last.pt").write_bytes(b"snapshot")
    (half_run / "tensorboard").mkdir()
    (half_run / "tensorboard" / "events.out.tfevents.1").write_bytes(b"events")
    (half_run / "policies" / "notes.md").write_text("mine")
    with pytest.raises(RunFolderError, match=r"not part of a run \(policies/notes.md\)"):
        train(small_config(), half_run, overwrite=True, progress_bar=False)
    (half_run / "policies" / "notes.md").unlink()
    assert train(small_config(), half_run, overwrite=True, progress_bar=False).finished
    # The old files are gone; the new run wrote its own snapshots.
    assert (half_run / "policies" / "last.pt").read_bytes() != b"snapshot"
    assert not (half_run / "tensorboard").exists()


def test_a_run_resumes_with_other_speed_settings(reference, half_run):
    """The speed fields are not part of a run's identity (the same maths, to float rounding)."""
    assert train(small_config(compute_backend="fast"), half_run, resume=True, progress_bar=False).finished
    assert len(pd.read_csv(half_run / "progress.csv")) == 4

