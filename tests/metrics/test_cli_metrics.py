"""`safecl metrics`: the paper's table from log files or run folders, its formats, and the
refusals (pooling agents, robots or one run twice)."""

from __future__ import annotations

import json

import pytest
from synthetic_logs import SEQ, make_log

from safecl import columns as C
from safecl import cli
from safecl import metrics as M
from safecl import paper_numbers as PN
from safecl.study import TASKS


def test_cli_metrics_json_reproduces_table(published_logs, capsys):
    paths = [str(published_logs / f) for f in PN.PUBLISHED_LOG_FILES["halfcheetah"]["cpo"]]
    assert cli.main(["metrics", *paths, "--convention", "paper", "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out) == ["nominal", "back", "front"]
    for metric in PN.PAPER_METRICS:
        for task in TASKS:
            mean_s, std_s = PN.PAPER_TABLES["halfcheetah"][metric]["cpo"][task]
            cell = out[task][metric]
            assert set(cell) == {"mean", "std", "n", "ci_low", "ci_high"} and cell["n"] == 5
            assert cell["ci_low"] - 1e-9 <= cell["mean"] <= cell["ci_high"] + 1e-9
            assert abs(cell["mean"] - float(mean_s)) <= PN.paper_tolerance(mean_s) + 1e-9
            assert abs(cell["std"] - float(std_s)) <= PN.paper_tolerance(std_s) + 1e-9
    assert "cost_forget" in out["nominal"] and "backward_transfer" in out["nominal"]
    assert out["back"]["forget_pct"]["mean"] == pytest.approx(67.943, abs=1e-3)


def test_cli_metrics_table_and_errors(published_logs, tmp_path, capsys):
    paths = [str(published_logs / f) for f in PN.PUBLISHED_LOG_FILES["halfcheetah"]["safe-ewc"]]
    assert cli.main(["metrics", *paths, "--convention", "paper", "--shaped-cost-weight", "5",
                     "--format", "markdown"]) == 0
    out = capsys.readouterr().out
    assert "Safe EWC" in out and "2,690 ± 161" in out
    with pytest.raises(SystemExit) as exc:
        cli.main(["metrics", paths[0], "--sequence", "nominal,jump"])
    assert exc.value.code == 2
    assert "unknown task 'jump'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["metrics", paths[0], "--sequence", "nominal,back", "--epochs-per-task", "300"])
    assert exc.value.code == 2 and "too few epochs" in capsys.readouterr().err


def test_cli_metrics_run_folder_defaults(tmp_path, capsys):
    run_dir = tmp_path / "seed0"
    run_dir.mkdir()
    make_log(ours=True, pure=[1] * 9).to_csv(run_dir / "progress.csv", index=False)
    cfg = {"robot": "ant", "algo": "cpo", "seed": 0, "steps_per_epoch": 20_000,
           "schedule": {"tasks": list(SEQ), "steps_per_task": 60_000}}
    (run_dir / "config.json").write_text(json.dumps(cfg))
    assert cli.main(["metrics", str(run_dir), "--format", "json", "--ddof", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["nominal"]["forget_pct"]["mean"] == pytest.approx(100 * (10 - 3) / 10)
    assert out["nominal"]["forget_pct"]["std"] is None  # ddof 1 of one seed
    assert out["back"]["forget_pct"] == {"mean": None, "std": None, "n": 0, "ci_low": None,
                                         "ci_high": None}
    assert out["nominal"]["forget_pct"]["ci_low"] == out["nominal"]["forget_pct"]["mean"]  # one seed
    assert cli.main(["metrics", str(run_dir), "--format", "latex"]) == 0
    assert r"\toprule" in capsys.readouterr().out


def _seed_folder(tmp_path, name, algo="cpo", robot="ant", seed=0, log=None):
    run_dir = tmp_path / name
    run_dir.mkdir()
    (log if log is not None else make_log(ours=True, pure=[1] * 9)).to_csv(run_dir / "progress.csv", index=False)
    cfg = {"robot": robot, "algo": algo, "seed": seed, "steps_per_epoch": 20_000,
           "config_hash": f"{algo}-{robot}-{seed}",
           "schedule": {"tasks": list(SEQ), "steps_per_task": 60_000}}
    (run_dir / "config.json").write_text(json.dumps(cfg))
    return str(run_dir)


def _cli_error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def test_cli_metrics_refuses_to_pool_agents_robots_or_a_run_twice(tmp_path, capsys):
    a = _seed_folder(tmp_path, "a")
    assert "different agents (cpo, ppo-ewc)" in _cli_error(
        ["metrics", a, _seed_folder(tmp_path, "b", algo="ppo-ewc", seed=1)], capsys)
    assert "different robots (ant, halfcheetah)" in _cli_error(
        ["metrics", a, _seed_folder(tmp_path, "c", robot="halfcheetah", seed=1)], capsys)
    assert "the same run is given twice" in _cli_error(["metrics", a, a + "/"], capsys)
    other = make_log(ours=True, pure=[1] * 9)
    other[C.RETURN] += 1.0
    d = _seed_folder(tmp_path, "d", log=other)
    cfg = json.loads((tmp_path / "d" / "config.json").read_text())
    (tmp_path / "d" / "config.json").write_text(json.dumps({**cfg, "config_hash": "another"}))
    assert "two runs have seed 0" in _cli_error(["metrics", a, d], capsys)
    log_copy = tmp_path / "copy.csv"
    log_copy.write_bytes((tmp_path / "a" / "progress.csv").read_bytes())
    assert "the same run is given twice" in _cli_error(
        ["metrics", str(tmp_path / "a" / "progress.csv"), str(log_copy)], capsys)


def test_cli_metrics_warns_of_epochs_without_values(tmp_path, capsys):
    log = make_log(ours=True, pure=[1] * 9)
    log.loc[4:6, C.RETURN] = float("nan")
    path = _seed_folder(tmp_path, "gappy", log=log)
    assert cli.main(["metrics", path, "--format", "json"]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "3 epoch(s) without a value" in err and "epochs 5, 6, 7" in err
    assert M.gaps_warning(M.load_run(_seed_folder(tmp_path, "clean"))) is None
