"""The follow-up study's logs read as runs (metrics.load_followup_runs), on the offline mirror or a
fetched copy (skipped without one): names mapped, Safe EWC unshaped, the metrics those of their
analysis, and what their logs show of their agents, computed."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from safecl import columns as C
from safecl import followup as F
from safecl import metrics as M
from safecl.analysis import followup as X
from safecl.study import PAPER_SEQUENCE, ROBOTS, TASKS


@pytest.fixture(scope="module")
def runs(followup_logs):
    return {robot: M.load_followup_runs(followup_logs, robot, seeds=None) for robot in ROBOTS}


def _their_analysis(df: pd.DataFrame, epochs: int = F.SEQUENCE_EPOCHS) -> dict[str, dict[str, float]]:
    """Their per-task numbers, written here from their definitions (not from our metrics): each
    task's rows concatenated over its visits; total cost = the visits' cost sums averaged; the
    forgetting ratio from the rows (E-1)(i+1) and (E+1)(i+1); the final reward at row (E-1)n."""
    ret, cost = df[C.RETURN].to_numpy(), df[C.COST].to_numpy()
    out = {}
    for task in TASKS:
        rows = np.concatenate([np.arange(v * epochs, (v + 1) * epochs)
                               for v, t in enumerate(PAPER_SEQUENCE) if t == task])
        r, c = ret[rows], cost[rows]
        n = len(rows) // epochs
        left = [r[(epochs - 1) * (i + 1)] for i in range(n - 1)]
        back = [r[(epochs + 1) * (i + 1)] for i in range(n - 1)]
        out[task] = {
            "total_cost": float(np.mean([c[v * epochs:(v + 1) * epochs].sum() for v in range(n)])),
            "forget_pct": float(np.mean([100 * (a - b) / abs(a) for a, b in zip(left, back)])),
            "final_reward": float(r[(epochs - 1) * n]),
        }
    return out


def test_every_agent_and_seed_is_read_under_our_names(runs):
    for robot in ROBOTS:
        expected = {agent: F.seeds_logged(robot, agent) for agent in F.AGENTS if F.seeds_logged(robot, agent)}
        assert {agent: tuple(r.seed for r in rs) for agent, rs in runs[robot].items()} == expected
        for agent, rs in runs[robot].items():
            for run in rs:
                assert (run.agent, run.robot) == (agent, robot) and run.epochs_per_task == F.SEQUENCE_EPOCHS
                assert (len(run.progress) == 400) == (run.unfinished is None)  # a short log says so
                assert run.unfinished is None or run.seed not in F.ANALYSED_SEEDS
    assert [r.seed for r in M.load_followup_runs(runs["ant"]["ppo"][0].path.parents[1], "ant")["ppo"]] == \
        list(F.ANALYSED_SEEDS)  # the default: the seeds their analysis reads


def test_their_column_names_become_ours(runs, followup_logs):
    run = runs["halfcheetah"]["ppo-lag"][0]
    raw = pd.read_csv(followup_logs / F.log_file("halfcheetah", "ppo-lag", 0))
    (theirs, ours), = F.COLUMNS.items()
    assert theirs in raw.columns and ours == C.LAGRANGE_MULTIPLIER
    assert ours in run.progress.columns and theirs not in run.progress.columns
    np.testing.assert_array_equal(run.progress[ours].to_numpy(), raw[theirs].to_numpy())


def test_safe_ewc_is_unshaped_and_nothing_else_is(runs, followup_logs):
    for robot in ROBOTS:
        run = runs[robot]["safe-ewc"][0]
        raw = pd.read_csv(followup_logs / F.log_file(robot, "safe-ewc", 0))
        np.testing.assert_allclose(run.progress[C.RETURN], raw["Metrics/EpRet"] + 5 * raw["Metrics/EpCost"])
        np.testing.assert_array_equal(run.progress[C.RETURN_SHAPED], raw["Metrics/EpRet"])
        other = runs[robot]["ppo-ewc"][0]
        raw = pd.read_csv(followup_logs / F.log_file(robot, "ppo-ewc", 0))
        np.testing.assert_array_equal(other.progress[C.RETURN], raw["Metrics/EpRet"])


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_paper_convention_is_their_analysis(runs, robot):
    for agent, rs in runs[robot].items():
        for run in rs[:2]:
            ours = M.task_metrics(run, convention="paper")
            for task, expected in _their_analysis(run.progress).items():
                for metric, value in expected.items():
                    assert ours[task][metric] == pytest.approx(value, rel=1e-12), (agent, run.seed, task, metric)


def test_the_cost_loss_variant_equals_ppo_ewc_in_every_column(runs):
    table = X.compare_logs(runs["halfcheetah"]["ewc-cost-loss"], runs["halfcheetah"]["ppo-ewc"])
    assert len(table) == len(F.seeds_logged("halfcheetah", "ewc-cost-loss")) >= 5
    assert table["first differing epoch"].isna().all()
    assert (table["equal columns"] == table["columns"]).all() and (table["epochs"] == 400).all()
    # every column both logs have but the wall times: nothing was left out of the comparison
    a, b = runs["halfcheetah"]["ewc-cost-loss"][0].progress, runs["halfcheetah"]["ppo-ewc"][0].progress
    shared = [c for c in a.columns if c in b.columns]
    assert table["columns"].iloc[0] == len([c for c in shared if not c.startswith(C.TIME_PREFIX)])
    assert not all(np.array_equal(a[c], b[c]) for c in shared if c.startswith(C.TIME_PREFIX))


def test_cf_ewc_is_ppo_ewc_until_the_first_task_ends(runs):
    for robot in ROBOTS:
        table = X.compare_logs(runs[robot]["cf-ewc"], runs[robot]["ppo-ewc"])
        assert (table["first differing epoch"] == F.SEQUENCE_EPOCHS + 1).all(), robot
        assert not table["differing there"].str.contains(C.RETURN).any()  # collected before the update


def test_their_ant_cpo_is_the_first_papers(runs, published_logs):
    table = X.compare_logs(runs["ant"]["cpo"], M.load_published_runs(published_logs, "ant")["cpo"])
    assert len(table) == 5 and table["first differing epoch"].isna().all()


def test_followup_metrics_is_the_tidy_frame_of_every_agent(followup_logs, runs):
    frame = M.followup_metrics(followup_logs, robots=("ant",))
    assert set(frame["agent"]) == set(runs["ant"]) and set(frame["task"]) == set(TASKS)
    cell = frame[(frame.agent == "cpo") & (frame.task == "nominal") & (frame.metric == "total_cost")].iloc[0]
    assert cell["n"] == 5
    expected = np.mean([_their_analysis(r.progress)["nominal"]["total_cost"] for r in runs["ant"]["cpo"]])
    assert cell["mean"] == pytest.approx(expected)


def test_unknown_robot_or_agent_is_named():
    with pytest.raises(ValueError, match="unknown robot 'hopper'"):
        M.load_followup_runs(".", "hopper")
    with pytest.raises(ValueError, match="unknown follow-up agent 'sac'"):
        M.load_followup_runs(".", "ant", agents=["sac"])
    with pytest.raises(ValueError, match="no Cost-loss EWC logs for ant"):
        F.log_file("ant", "ewc-cost-loss", 0)
