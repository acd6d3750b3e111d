"""Tests of safecl.metrics: the paper's tables from the published logs, each metric on small
hand-computed logs under both conventions, aggregation over seeds, errors, tables and the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safecl import cli
from safecl import metrics as M
from safecl import paper_numbers as P
from safecl.study import PAPER_SEQUENCE

# --- the published tables -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def published(published_logs):
    return M.published_metrics(published_logs, convention="paper", ddof=0)


CELLS = [
    (robot, metric, agent, task)
    for robot in P.PAPER_ROBOTS
    for metric in P.PAPER_METRICS
    for agent in P.PAPER_AGENTS
    for task in P.PAPER_TASKS
]


def _ours(frame, robot, metric, agent, task):
    row = frame[(frame.robot == robot) & (frame.metric == metric) & (frame.agent == agent)
                & (frame.task == task)]
    assert len(row) == 1
    return float(row["mean"].iloc[0]), float(row["std"].iloc[0]), int(row["n"].iloc[0])


@pytest.mark.parametrize("robot,metric,agent,task", CELLS, ids=["-".join(c) for c in CELLS])
def test_paper_tables_reproduced(published, robot, metric, agent, task):
    mean_s, std_s = P.PAPER_TABLES[robot][metric][agent][task]
    mean, std, n = _ours(published, robot, metric, agent, task)
    assert n == 5
    assert abs(mean - float(mean_s)) <= P.paper_tolerance(mean_s) + 1e-9, (mean, mean_s)
    misprint = P.KNOWN_MISPRINTS.get((robot, metric, agent, task, "std"))
    if misprint:
        printed, from_logs, _ = misprint
        assert std_s == printed == "91.8"
        assert abs(std - float(from_logs)) <= P.paper_tolerance(from_logs) + 1e-9
        assert abs(std - float(printed)) > 5  # the logs really disagree with the print
    else:
        assert abs(std - float(std_s)) <= P.paper_tolerance(std_s) + 1e-9, (std, std_s)


def test_compare_with_paper_all_within_print(published):
    for robot in P.PAPER_ROBOTS:
        cmp_df = M.compare_with_paper(published, robot)
        assert len(cmp_df) == 27
        assert cmp_df.within_print.all()
        assert (cmp_df.diff_in_std.abs() < 0.02).all()
        assert cmp_df.note.astype(bool).sum() == (1 if robot == "halfcheetah" else 0)


def test_paper_tables_render(published):
    table = M.metrics_table(published, "halfcheetah")
    md = table.to_markdown()
    assert "Total Cost ↓" in md and "Forget % ↓" in md and "Final Reward ↑" in md
    assert "**17.4 ± 19.9**" in md  # Safe EWC: lowest front cost, in bold
    assert "**4690.1 ± 429.6**" in md  # PPO+EWC: highest nominal final reward
    assert "| CPO | 787.4 ± 112.1 |" in md
    tex = table.to_latex()
    assert r"\toprule" in tex and r"\midrule" in tex and r"\bottomrule" in tex
    assert r"\textbf{17.4 $\pm$ 19.9}" in tex and r"Forget \% $\downarrow$" in tex
    page = table.to_html()
    assert page.startswith("<table") and "<strong>17.4 ± 19.9</strong>" in page
    assert 'rowspan="3"' in page
    assert table._repr_html_() == page
    cmp = M.comparison_table(published, "halfcheetah")
    md = cmp.to_markdown()
    assert "707.1 ± 91.8†" in md and "707.1 ± 81.8" in md and "81.8" in md.split("†")[-1]
    assert r"\cmidrule" in cmp.to_latex()
    with pytest.raises(ValueError, match="several robots"):
        M.metrics_table(published)


def test_published_tidy_columns(published):
    assert list(published.columns) == list(M.TIDY_COLUMNS)
    assert set(published.metric) == set(M.METRICS)
    assert (published.ci_low <= published["mean"] + 1e-9).all()
    assert (published.ci_high >= published["mean"] - 1e-9).all()


def test_clean_convention_on_published_logs(published_logs):
    """The clean convention runs on SafePO logs, estimating window purity from EpLen."""
    runs = M.load_published_runs(published_logs, "halfcheetah")["ppo-ewc"]
    clean = M.task_metrics(runs[0], PAPER_SEQUENCE, 50, "clean")
    paper = M.task_metrics(runs[0], PAPER_SEQUENCE, 50, "paper")
    # the paper's front cost sums windows still full of the nominal episodes before it
    assert clean["front"]["total_cost"] < paper["front"]["total_cost"]
    assert set(clean) == {"nominal", "back", "front"}


# --- small synthetic logs -----------------------------------------------------------------------

SEQ = ("nominal", "back", "nominal")
E = 3
RET = [1.0, 2.0, 10.0, 5.0, 6.0, 7.0, 3.0, 8.0, 12.0]
COSTS = [0.0, 0.0, 4.0, 1.0, 1.0, 1.0, 9.0, 7.0, 5.0]


def make_log(ret=RET, cost=COSTS, *, ours=False, pure=None, ep_len=1000.0, steps_per_epoch=20_000,
             evals=None, episodes_cost=None, episodes_ret=None):
    n = len(ret)
    df = pd.DataFrame({
        M.RETURN: ret,
        M.COST: cost,
        M.EP_LEN: [ep_len] * n,
        M.EPOCH: np.arange(1, n + 1),
        M.TOTAL_STEPS: np.arange(1, n + 1) * steps_per_epoch,
    })
    if ours:
        tasks = [t for t in SEQ for _ in range(E)]
        df[M.TASK_NAME] = tasks
        df[M.TASK_INDEX] = [k for k in range(len(SEQ)) for _ in range(E)]
        df[M.TASK_VISIT] = [0, 0, 0, 0, 0, 0, 1, 1, 1]
        df[M.RETURN_SHAPED] = df[M.RETURN]
    if pure is not None:
        df[M.WINDOW_PURE] = pure
    if episodes_cost is not None:
        df[M.EPISODES_COST] = episodes_cost
    if episodes_ret is not None:
        df[M.EPISODES_RETURN] = episodes_ret
    for col, vals in (evals or {}).items():
        df[col] = vals
    return df


def test_paper_convention_hand_computed():
    m = M.task_metrics(make_log(), SEQ, E, "paper")
    nom = m["nominal"]
    # nominal rows concatenated: R = [1, 2, 10, 3, 8, 12]; final = R[2], immediate = R[4]
    assert nom["forget_pct"] == pytest.approx(100 * (10 - 8) / 10)
    assert nom["final_reward"] == pytest.approx(8.0)  # R[(E-1)*n] = R[4]: the drift
    assert nom["total_cost"] == pytest.approx(((0 + 0 + 4) + (9 + 7 + 5)) / 2)
    assert nom["cost_forget"] == pytest.approx(7 - 4)  # C[4] - C[2]
    assert nom["forward_transfer"] == pytest.approx(((3 - 1) + (8 - 2) + (12 - 10)) / 3)
    assert nom["backward_transfer"] == pytest.approx(8 - 10)
    back = m["back"]
    assert back["final_reward"] == pytest.approx(7.0)
    assert back["total_cost"] == pytest.approx(3.0)
    for key in ("forget_pct", "cost_forget", "forward_transfer", "backward_transfer"):
        assert math.isnan(back[key])
    assert list(m) == ["nominal", "back"]


def test_clean_train_uses_window_purity():
    pure = [1, 1, 1, 0, 1, 1, 0, 0, 1]
    m = M.task_metrics(make_log(pure=pure), SEQ, E, "clean-train")["nominal"]
    # final = row 2 (10), immediate = first pure epoch of the revisit = row 8 (12)
    assert m["forget_pct"] == pytest.approx(100 * (10 - 12) / 10)
    assert m["final_reward"] == pytest.approx(12.0)
    assert m["cost_forget"] == pytest.approx(5 - 4)
    # per visit: E x mean over pure epochs -> visit 0: 3 * 4/3, visit 1: 3 * 5
    assert m["total_cost"] == pytest.approx((4 + 15) / 2)
    # AUC over epoch offsets where both visits are pure (offset 2 only): 12 - 10
    assert m["forward_transfer"] == pytest.approx(2.0)
    assert m["backward_transfer"] == pytest.approx(12 - 10)
    pure2 = [1, 1, 1, 0, 1, 1, 0, 1, 1]
    m2 = M.task_metrics(make_log(pure=pure2), SEQ, E, "clean")["nominal"]  # no eval: as clean-train
    assert m2["forget_pct"] == pytest.approx(100 * (10 - 8) / 10)
    assert m2["total_cost"] == pytest.approx((4 + 3 * 6) / 2)


def test_clean_estimates_purity_from_episode_length():
    # 20 episodes of 1000 steps in 20,000-step epochs: the first epoch of a visit is skipped
    m = M.task_metrics(make_log(), SEQ, E, "clean")["nominal"]
    assert m["forget_pct"] == pytest.approx(100 * (10 - 8) / 10)
    # 10,000-step epochs: two epochs needed
    m = M.task_metrics(make_log(steps_per_epoch=10_000), SEQ, E, "clean")["nominal"]
    assert m["forget_pct"] == pytest.approx(100 * (10 - 12) / 10)
    # short episodes (Ant falling): still one epoch, the straddling episodes' epoch
    m = M.task_metrics(make_log(ep_len=80.0), SEQ, E, "clean")["nominal"]
    assert m["forget_pct"] == pytest.approx(20.0)


def test_clean_uses_eval_columns():
    nan = math.nan
    ev = [nan, nan, 100.0, nan, nan, 60.0, nan, nan, 90.0]
    evc = [nan, nan, 5.0, nan, nan, 11.0, nan, nan, 2.0]
    log = make_log(ours=True, pure=[1] * 9, evals={"Eval/nominal/EpRet": ev, "Eval/nominal/EpCost": evc})
    m = M.task_metrics(log, convention="clean")  # sequence and E from the Task columns
    nom = m["nominal"]
    # final: eval at the end of the first visit (100); immediate: eval just before the revisit,
    # at the end of the intervening back visit (60)
    assert nom["forget_pct"] == pytest.approx(40.0)
    assert nom["final_reward"] == pytest.approx(90.0)
    assert nom["cost_forget"] == pytest.approx(11.0 - 5.0)
    assert nom["backward_transfer"] == pytest.approx(90.0 - 100.0)
    assert nom["forward_transfer"] == pytest.approx(90.0 - 100.0)  # only the last offsets evaluated
    # back has no eval columns: training numbers
    assert m["back"]["final_reward"] == pytest.approx(7.0)
    # clean-train ignores the evaluation
    tr = M.task_metrics(log, convention="clean-train")["nominal"]
    assert tr["forget_pct"] == pytest.approx(100 * (10 - 3) / 10)
    assert tr["final_reward"] == pytest.approx(12.0)


def test_clean_total_cost_from_episode_costs():
    nan = math.nan
    ec = [1.0, nan, 3.0, 2.0, 2.0, 2.0, 4.0, 4.0, nan]
    log = make_log(ours=True, pure=[0, 1, 1, 0, 1, 1, 0, 1, 1], episodes_cost=ec)
    m = M.task_metrics(log, SEQ, E, "clean")
    assert m["nominal"]["total_cost"] == pytest.approx((3 * 2.0 + 3 * 4.0) / 2)
    assert m["back"]["total_cost"] == pytest.approx(6.0)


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
    assert df[M.RETURN].tolist() == pytest.approx([r + 5 * c for r, c in zip(RET, COSTS)])
    assert df[M.RETURN_SHAPED].tolist() == pytest.approx(RET)
    run = M.load_run(f)
    assert (run.agent, run.robot, run.seed) == ("safe-ewc", "halfcheetah", 0)
    ours = tmp_path / "ours.csv"
    make_log(ours=True).to_csv(ours, index=False)
    with pytest.raises(ValueError, match="EpRetShaped"):
        M.read_progress(ours, shaped_cost_weight=5)


# --- properties -------------------------------------------------------------------------------

finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False).filter(lambda x: abs(x) > 1e-3)


@settings(max_examples=25, deadline=None)
@given(value=finite, convention=st.sampled_from(["paper", "clean", "clean-train"]))
def test_forget_of_constant_return_is_zero(value, convention):
    log = make_log(ret=[value] * 9)
    m = M.task_metrics(log, SEQ, E, convention)["nominal"]
    assert m["forget_pct"] == pytest.approx(0.0, abs=1e-9)
    assert m["forward_transfer"] == pytest.approx(0.0, abs=1e-9)
    assert m["final_reward"] == pytest.approx(value)


@settings(max_examples=25, deadline=None)
@given(
    costs=st.lists(st.floats(min_value=0, max_value=1e3), min_size=9, max_size=9),
    k=st.floats(min_value=0.0, max_value=100.0),
    convention=st.sampled_from(["paper", "clean", "clean-train"]),
)
def test_total_cost_scales_linearly(costs, k, convention):
    a = M.task_metrics(make_log(cost=costs), SEQ, E, convention)
    b = M.task_metrics(make_log(cost=[k * c for c in costs]), SEQ, E, convention)
    for task in a:
        assert b[task]["total_cost"] == pytest.approx(k * a[task]["total_cost"], rel=1e-9, abs=1e-9)


@settings(max_examples=25, deadline=None)
@given(values=st.lists(st.floats(min_value=-1e6, max_value=1e6), min_size=1, max_size=12))
def test_bootstrap_ci_contains_mean(values):
    s = M.summarize(values, n_boot=500)
    tol = 1e-9 * (1 + abs(s["mean"]))
    assert s["ci_low"] - tol <= s["mean"] <= s["ci_high"] + tol
    assert s["n"] == len(values)


# --- aggregation --------------------------------------------------------------------------------


def test_aggregate_mean_std_ddof():
    per_seed = [{"nominal": {"total_cost": v, "forget_pct": -v}} for v in (1.0, 2.0, 3.0, 4.0)]
    a0 = M.aggregate(per_seed)  # ddof 0
    s = a0["nominal"]["total_cost"]
    assert s["mean"] == pytest.approx(2.5)
    assert s["std"] == pytest.approx(math.sqrt(1.25))
    assert s["n"] == 4
    assert s["ci_low"] < 2.5 < s["ci_high"]
    assert 1.0 <= s["ci_low"] and s["ci_high"] <= 4.0
    a1 = M.aggregate(per_seed, ddof=1)
    assert a1["nominal"]["total_cost"]["std"] == pytest.approx(math.sqrt(5 / 3))
    assert a1["nominal"]["forget_pct"]["mean"] == pytest.approx(-2.5)
    # the fixed generator seed makes the CI reproducible
    assert M.aggregate(per_seed)["nominal"]["total_cost"] == s


def test_aggregate_single_seed_and_nan():
    one = M.aggregate([{"back": {"final_reward": 7.0}}])["back"]["final_reward"]
    assert one == {"mean": 7.0, "std": 0.0, "n": 1, "ci_low": 7.0, "ci_high": 7.0}
    assert math.isnan(M.aggregate([{"back": {"final_reward": 7.0}}], ddof=1)["back"]["final_reward"]["std"])
    mixed = M.aggregate([{"back": {"forget_pct": math.nan}}, {"back": {"forget_pct": 4.0}}])
    assert mixed["back"]["forget_pct"]["n"] == 1 and mixed["back"]["forget_pct"]["mean"] == 4.0
    none = M.aggregate([{"back": {"forget_pct": math.nan}}])["back"]["forget_pct"]
    assert none["n"] == 0 and math.isnan(none["mean"])
    with pytest.raises(ValueError):
        M.aggregate([])


def test_tidy_frame():
    agg = M.aggregate([{"nominal": {"total_cost": 1.0}}, {"nominal": {"total_cost": 3.0}}])
    df = M.tidy({("PPO+EWC", "ant"): agg, "cpo": agg}, robot="halfcheetah")
    assert list(df.columns) == list(M.TIDY_COLUMNS)
    assert df.agent.tolist() == ["ppo-ewc", "cpo"]
    assert df.robot.tolist() == ["ant", "halfcheetah"]
    assert df["mean"].tolist() == [2.0, 2.0] and df["n"].tolist() == [2, 2]


# --- errors -------------------------------------------------------------------------------------


def test_error_missing_column_is_named(tmp_path):
    f = tmp_path / "not_a_log.csv"
    pd.DataFrame({"Metrics/EpRet": [1.0], "foo": [2]}).to_csv(f, index=False)
    with pytest.raises(ValueError, match="Metrics/EpCost"):
        M.read_progress(f)
    with pytest.raises(ValueError, match="Metrics/EpRet"):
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


def test_error_too_few_epochs():
    with pytest.raises(ValueError, match="too few epochs.*needs 12"):
        M.task_metrics(make_log(), ("nominal", "back", "nominal", "front"), E, "paper")
    with pytest.raises(ValueError, match="too few epochs"):
        M.task_metrics(make_log())  # the paper's 8 x 50 epochs


def test_error_unknown_task_and_bad_arguments():
    with pytest.raises(ValueError, match="unknown task 'jump'.*nominal, back, front"):
        M.task_metrics(make_log(), ("nominal", "jump", "nominal"), E)
    # a task the log names is valid
    log = make_log(evals={"Eval/middle/EpRet": [0.0] * 9})
    assert "middle" in M.task_metrics(log, ("nominal", "middle", "nominal"), E, "paper")
    with pytest.raises(ValueError, match="convention"):
        M.task_metrics(make_log(), SEQ, E, "sloppy")
    with pytest.raises(ValueError, match="positive integer"):
        M.task_metrics(make_log(), SEQ, 0)
    with pytest.raises(ValueError, match="Task/Name"):
        M.task_metrics(make_log(ours=True), ("nominal", "front", "nominal"), E)


# --- command line -------------------------------------------------------------------------------


def test_cli_metrics_json_reproduces_table(published_logs, capsys):
    paths = [str(published_logs / f) for f in P.PUBLISHED_LOG_FILES["halfcheetah"]["cpo"]]
    assert cli.main(["metrics", *paths, "--convention", "paper", "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out) == ["nominal", "back", "front"]
    for metric in P.PAPER_METRICS:
        for task in P.PAPER_TASKS:
            mean_s, std_s = P.PAPER_TABLES["halfcheetah"][metric]["cpo"][task]
            cell = out[task][metric]
            assert set(cell) == {"mean", "std", "n", "ci_low", "ci_high"} and cell["n"] == 5
            assert cell["ci_low"] - 1e-9 <= cell["mean"] <= cell["ci_high"] + 1e-9
            assert abs(cell["mean"] - float(mean_s)) <= P.paper_tolerance(mean_s) + 1e-9
            assert abs(cell["std"] - float(std_s)) <= P.paper_tolerance(std_s) + 1e-9
    assert "cost_forget" in out["nominal"] and "backward_transfer" in out["nominal"]
    assert out["back"]["forget_pct"]["mean"] == pytest.approx(67.943, abs=1e-3)


def test_cli_metrics_table_and_errors(published_logs, tmp_path, capsys):
    paths = [str(published_logs / f) for f in P.PUBLISHED_LOG_FILES["halfcheetah"]["safe-ewc"]]
    assert cli.main(["metrics", *paths, "--convention", "paper", "--shaped-cost-weight", "5",
                     "--format", "markdown"]) == 0
    out = capsys.readouterr().out
    assert "Safe EWC" in out and "2692.6 ± 161.5" in out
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
    other["Metrics/EpRet"] += 1.0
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
    log.loc[4:6, "Metrics/EpRet"] = float("nan")
    path = _seed_folder(tmp_path, "gappy", log=log)
    assert cli.main(["metrics", path, "--format", "json"]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "3 epoch(s) without a value" in err and "epochs 5, 6, 7" in err
    assert M.gaps_warning(M.load_run(_seed_folder(tmp_path, "clean"))) is None


def test_paper_convention_reads_the_safepo_columns_the_authors_logged_when_present():
    # Our Metrics/EpRet is the window at the epoch's end; the authors' EpRet is our EpRetSafePO.
    log = make_log()
    same = M.task_metrics(log, SEQ, E, "paper")
    log[M.RETURN_SAFEPO] = log[M.RETURN] * 2.0
    log[M.COST_SAFEPO] = log[M.COST] + 1.0
    m = M.task_metrics(log, SEQ, E, "paper")["nominal"]
    assert m["final_reward"] == pytest.approx(16.0)  # 2 x R[4]
    assert m["total_cost"] == pytest.approx(((1 + 1 + 5) + (10 + 8 + 6)) / 2)
    assert m["forget_pct"] == pytest.approx(same["nominal"]["forget_pct"])  # a ratio: scale-free
    # A log whose SafePO columns have gaps (e.g. written before they existed) keeps EpRet/EpCost.
    log.loc[0, M.RETURN_SAFEPO] = np.nan
    assert M.task_metrics(log, SEQ, E, "paper")["nominal"]["final_reward"] == pytest.approx(8.0)
