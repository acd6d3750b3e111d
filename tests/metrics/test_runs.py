"""metrics.runs: reading a log or a run folder, its config, Safe EWC's shaping undone, the run
folders under a path, and the errors a bad file gets."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from synthetic_logs import COSTS, RET, SEQ, make_log

from safecl import columns as C
from safecl import metrics as M


def test_run_folder_with_config(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    make_log(ours=True, pure=[1] * 9).to_csv(run_dir / "progress.csv", index=False)
    cfg = {"robot": "halfcheetah", "algo": "ppo-ewc", "seed": 3, "steps_per_epoch": 20_000,
           "schedule": {"tasks": list(SEQ), "steps_per_task": 60_000}}
    (run_dir / "config.json").write_text(json.dumps(cfg))
    run = M.load_run(run_dir)
    assert run.name == "run" and run.agent == "ppo-ewc" and run.seed == 3
    assert run.sequence == SEQ and run.epochs_per_task == 3
    m = M.task_metrics(run, convention="clean")
    assert m["nominal"]["forget_pct"] == pytest.approx(100 * (10 - 3) / 10)
    again = M.task_metrics(run_dir, convention="clean")
    assert pd.DataFrame(again).equals(pd.DataFrame(m))
    assert M.load_run(run_dir / "progress.csv").config == cfg


def test_shaped_cost_weight(tmp_path):
    f = tmp_path / "safe_ewc_cheetah0.csv"
    make_log().to_csv(f, index=False)
    df = M.read_progress(f, shaped_cost_weight=5)
    assert df[C.RETURN].tolist() == pytest.approx([r + 5 * c for r, c in zip(RET, COSTS)])
    assert df[C.RETURN_SHAPED].tolist() == pytest.approx(RET)
    run = M.load_run(f)
    assert (run.agent, run.robot, run.seed) == ("safe-ewc", "halfcheetah", 0)
    ours = tmp_path / "ours.csv"
    make_log(ours=True).to_csv(ours, index=False)
    with pytest.raises(ValueError, match="EpRetShaped"):
        M.read_progress(ours, shaped_cost_weight=5)


def test_error_missing_column_is_named(tmp_path):
    f = tmp_path / "not_a_log.csv"
    pd.DataFrame({C.RETURN: [1.0], "foo": [2]}).to_csv(f, index=False)
    with pytest.raises(ValueError, match=C.COST):
        M.read_progress(f)
    with pytest.raises(ValueError, match=C.RETURN):
        M.task_metrics(pd.DataFrame({"x": [1]}))


def test_error_empty_file(tmp_path):
    f = tmp_path / "empty.csv"
    f.write_text("")
    with pytest.raises(ValueError, match="empty"):
        M.read_progress(f)
    g = tmp_path / "header.csv"
    g.write_text("Metrics/EpRet,Metrics/EpCost\n")
    with pytest.raises(ValueError, match="no epochs"):
        M.read_progress(g)
    with pytest.raises(FileNotFoundError):
        M.read_progress(tmp_path / "missing.csv")
    with pytest.raises(FileNotFoundError):
        M.read_progress(tmp_path)  # a folder without progress.csv


def test_find_runs_expands_folders_and_group_by_agent_keeps_one_robot(tmp_path):
    for name, algo in (("a", "PPO+EWC"), ("b", "ppo_ewc"), ("c", "cpo")):
        folder = tmp_path / "study" / name
        folder.mkdir(parents=True)
        (folder / "progress.csv").write_text(f"{C.RETURN},{C.COST}\n1,0\n")
        (folder / "config.json").write_text(f'{{"algo": "{algo}", "robot": "ant"}}')
    found = M.find_runs([tmp_path / "study"])
    assert [p.name for p in found] == ["a", "b", "c"]
    groups = M.group_by_agent([M.load_run(p) for p in found])
    assert {k: len(v) for k, v in groups.items()} == {"ppo-ewc": 2, "cpo": 1}
    with pytest.raises(FileNotFoundError):
        M.find_runs([tmp_path / "nowhere"])
