"""``safecl grid --sweep KEY=v1,v2,...``: one set of runs per value, each in its own folder."""

from __future__ import annotations

import pytest

from safecl.grid.specs import parse_sweep, study_specs, swept
from safecl.runfolder import read_run_config


def test_parse_sweep_reads_each_value_as_set_does():
    assert parse_sweep("cost_limit=10,25") == ("cost_limit", (("10", 10.0), ("25", 25.0)))
    assert parse_sweep("hidden_sizes=64,64;32") == ("hidden_sizes", (("64,64", (64, 64)), ("32", (32,))))
    assert parse_sweep("init=orthogonal") == ("init", (("orthogonal", "orthogonal"),))
    for bad, message in (("cost_limit", "not of the form"), ("seed=0,1", "use --seeds"),
                         ("processes=1,2", "not part of a run's identity"),
                         ('extra_tasks={"a": []}', "in a grid call of its own"),
                         ("cost_limit=10,,25", "an empty value"), ("cost_limit=10,10", "repeated"),
                         ("nope=1,2", "unknown config field"), ("cost_limit=a,b", "expected float")):
        with pytest.raises(ValueError, match=message):
            parse_sweep(bad)


def test_swept_specs_are_named_after_their_value():
    specs = swept(study_specs("smoke", robots=("halfcheetah",), algos=("ppo",), seeds=(0,),
                              cost_limit=10.0), "cost_limit", "10")
    assert [s.name for s in specs] == ["halfcheetah/ppo/seed0 cost_limit=10"]


def test_grid_sweep_trains_each_value_into_its_own_folder(tmp_path, capsys):
    from safecl.cli import main

    argv = ["grid", "--profile", "smoke", "--robots", "halfcheetah", "--algos", "ppo", "--seeds", "0",
            "--lambda-study", "no", "--results", str(tmp_path), "--max-parallel", "1",
            "--processes", "1", "--report-every", "60", "--set", "steps_per_task=400",
            "--sweep", "cost_limit=10,25"]
    assert main(argv) in (None, 0)
    assert "2 runs" in capsys.readouterr().out
    folders = sorted((tmp_path / "study" / "halfcheetah" / "ppo").iterdir())
    assert len(folders) == 2
    configs = [read_run_config(f) for f in folders]
    assert sorted(c.cost_limit for c in configs) == [10.0, 25.0]
    assert all(c.steps_per_task == 400 for c in configs)
    # a second call finds both finished and trains nothing
    assert main(argv) in (None, 0)
    assert sorted((tmp_path / "study" / "halfcheetah" / "ppo").iterdir()) == folders


def test_grid_sweep_refuses_a_field_given_twice(tmp_path, capsys):
    from safecl.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["grid", "--profile", "smoke", "--lambda-study", "no", "--results", str(tmp_path),
              "--set", "cost_limit=5", "--sweep", "cost_limit=10,25"])
    assert exc.value.code == 2
    assert "--sweep cost_limit and --set cost_limit" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["grid", "--profile", "smoke", "--results", str(tmp_path), "--sweep", "ewc_lambda=1,5"])
    assert "--sweep ewc_lambda: fixed by the lambda study" in capsys.readouterr().err
    assert not (tmp_path / "study").exists()
