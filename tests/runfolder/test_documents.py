"""status.json's record of sittings: which machine trained which epochs of a run."""

from __future__ import annotations

import json

from safecl.runfolder import new_sitting, run_sittings, run_status, sittings_before, this_machine, write_status


def test_a_status_written_without_sittings_keeps_those_the_file_records(tmp_path):
    first, second = new_sitting(0), new_sitting(4)
    write_status(tmp_path, "running", 4, 10, [first, second])
    write_status(tmp_path, "finished", 10, 10)  # e.g. a repair: it knows nothing of sittings
    assert run_status(tmp_path)["state"] == "finished"
    assert run_sittings(tmp_path) == [first, second]


def test_runs_from_before_sittings_and_unreadable_statuses_have_none(tmp_path):
    (tmp_path / "status.json").write_text(json.dumps({"state": "finished", "epoch": 3}))
    assert run_sittings(tmp_path) == []
    (tmp_path / "status.json").write_text("{not json")
    assert run_sittings(tmp_path) == []
    assert run_sittings(tmp_path / "absent") == []


def test_a_sitting_that_started_at_or_after_the_checkpoint_left_nothing():
    sittings = [{"from_epoch": 0}, {"from_epoch": 5}, {"from_epoch": 7}]
    # resumed from epoch 7: epochs 1-5 from the first, 6-7 from the second
    assert sittings_before(sittings, 7) == sittings[:2]
    # a checkpoint at 5 put back: the second sitting's epochs are gone with it
    assert sittings_before(sittings, 5) == sittings[:1]
    assert sittings_before(sittings, 0) == []


def test_a_sitting_names_the_machine_and_when_it_started():
    sitting = new_sitting(3)
    assert sitting["from_epoch"] == 3 and sitting["started"].endswith("+00:00")
    machine = this_machine()
    assert machine["cpu"] and machine["cores"] >= 1 and machine["torch_threads"] >= 1
    assert sitting["machine"] == machine
