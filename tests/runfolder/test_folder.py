"""RunFolder: a run folder's paths, and what its files hold, each damaged file named in one line."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys

import pytest

from safecl import columns as C
from safecl import metrics as M
from safecl.identity import config_hash
from safecl.runfolder import CorruptFileError, RunFolder, read_progress_frame


def test_the_paths_are_the_on_disk_names_joined_to_the_folder(tmp_path):
    run = RunFolder(str(tmp_path / "run"))  # a str is taken too; nothing is read or made
    assert run.path == tmp_path / "run" and not run.path.exists()
    assert run.config_path == tmp_path / "run" / "config.json"
    assert run.status_path == tmp_path / "run" / "status.json"
    assert run.progress_path == tmp_path / "run" / "progress.csv"
    assert run.checkpoints_dir == tmp_path / "run" / "checkpoints"
    assert run.checkpoint_path == tmp_path / "run" / "checkpoints" / "last.pt"
    assert run.kept_checkpoint_path(12) == tmp_path / "run" / "checkpoints" / "epoch0012.pt"
    assert run.policies_dir == tmp_path / "run" / "policies"
    assert run == RunFolder(tmp_path / "run") and len({run, RunFolder(tmp_path / "run")}) == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        run.path = tmp_path  # type: ignore[misc]


def test_a_trained_folder_reads_back_its_config_status_log_and_checkpoint(trained_run):
    cfg, out = trained_run
    run = RunFolder(out)
    assert run.config() == cfg == run.config(verify=True)
    assert run.document()["config_hash"] == config_hash(cfg)
    assert run.status()["state"] == "finished" and run.status()["epoch"] == cfg.total_epochs
    frame = run.progress()
    assert frame[C.EPOCH].tolist() == list(range(1, cfg.total_epochs + 1))
    assert {C.RETURN, C.COST, C.TASK_NAME} <= set(frame.columns)
    only = run.progress([C.TIME_TOTAL, C.EPOCH])
    assert list(only.columns) == [C.TIME_TOTAL, C.EPOCH] and len(only) == cfg.total_epochs
    lines, good = run.log()
    assert good == cfg.total_epochs and len(lines) == cfg.total_epochs + 1
    assert run.checkpoint().epoch == cfg.total_epochs and run.is_finished()


def test_an_absent_folder_reads_as_missing_and_its_log_as_no_file(tmp_path):
    run = RunFolder(tmp_path / "none")
    assert run.status() == {"state": "missing", "epoch": 0}
    assert run.log() == ([], 0) and not run.is_finished()
    with pytest.raises(FileNotFoundError):
        run.progress()
    with pytest.raises(FileNotFoundError):
        run.config()


def _one_line(exc: BaseException, *needles: str) -> None:
    text = str(exc)
    assert "\n" not in text, text
    for needle in needles:
        assert needle in text, text


@pytest.mark.parametrize("content, problem", [
    (b"", "progress.csv: is empty"),
    (b"\x00\xff\xfe garbage", "progress.csv: is not a text progress log"),
    (b"a,b\n1,2\n3,4,5,6\n", "progress.csv: is not a CSV progress log (Error tokenizing data"),
])
def test_a_damaged_log_is_one_error_naming_the_file_for_every_reader(tmp_path, content, problem):
    run = RunFolder(tmp_path)
    run.progress_path.write_bytes(content)
    with pytest.raises(CorruptFileError) as folder_error:
        run.progress()
    _one_line(folder_error.value, str(run.progress_path), problem)
    with pytest.raises(ValueError) as metrics_error:  # the metrics read it through the same parser
        M.read_progress(tmp_path)
    assert str(metrics_error.value) == str(folder_error.value)


def test_a_log_without_an_asked_column_names_the_file_and_the_column(tmp_path):
    run = RunFolder(tmp_path)
    run.progress_path.write_text(f"{C.EPOCH},{C.RETURN}\n1,2.5\n")
    assert read_progress_frame(run.progress_path, [C.RETURN])[C.RETURN].tolist() == [2.5]
    with pytest.raises(CorruptFileError) as caught:
        run.progress([C.EPOCH, C.TIME_TOTAL])
    _one_line(caught.value, f"{run.progress_path}: has no column {C.TIME_TOTAL!r}")


def test_a_damaged_config_or_status_is_one_error_naming_the_file(trained_run, tmp_path):
    _, out = trained_run
    run = RunFolder(tmp_path / "run")
    shutil.copytree(out, run.path)
    run.config_path.write_text("{not json")
    for read in (run.document, run.config, lambda: run.config(verify=True)):
        with pytest.raises(CorruptFileError) as caught:
            read()
        _one_line(caught.value, f"{run.config_path}: is not valid JSON")
    run.status_path.write_text(json.dumps([1, 2]))
    with pytest.raises(CorruptFileError) as caught:
        run.status()
    _one_line(caught.value, f"{run.status_path}: does not hold a JSON object")
    assert not run.is_finished()
    run.checkpoint_path.write_bytes(b"garbage")
    with pytest.raises(CorruptFileError) as caught:
        run.checkpoint()
    _one_line(caught.value, f"{run.checkpoint_path}: cannot be read as a checkpoint")


def test_an_edited_config_is_refused_only_when_verified(trained_run, tmp_path):
    cfg, out = trained_run
    run = RunFolder(tmp_path / "run")
    shutil.copytree(out, run.path)
    doc = run.document()
    run.config_path.write_text(json.dumps({**doc, "seed": doc["seed"] + 1}))
    assert run.config().seed == cfg.seed + 1
    with pytest.raises(CorruptFileError, match="was edited after the run started"):
        run.config(verify=True)


def test_reading_run_folders_loads_neither_torch_nor_pandas_until_a_frame_is_asked_for():
    code = ("import sys; from safecl.runfolder import RunFolder; "
            "print(sorted({'torch', 'pandas'} & set(sys.modules))); "
            "import safecl.metrics; print(sorted({'torch'} & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["[]", "[]"]
