"""The working-ewc study: its runs, where they live, and the rule that chooses lambda*."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from safecl import columns as C
from safecl import metrics as M
from safecl.identity import config_hash
from safecl.experiments import working_ewc as W
from safecl.experiments.grid import lambda_specs, study_specs
from safecl.paths import project_root


def finals(rows):
    return pd.DataFrame(rows, columns=["lambda", "seed", "nominal", "back"])


def test_the_rule_picks_the_best_mean_of_remembering_and_learning():
    # scores (nominal + back) / 2, seed 0 and seed 1: lambda 1: 200, 300 (mean 250);
    # lambda 5: 300, 210 (mean 255, population std 45); lambda 10: 150, 150 (mean 150)
    choice = W.choose_lambda(finals([
        (1.0, 0, 100, 300), (1.0, 1, 200, 400),
        (5.0, 0, 400, 200), (5.0, 1, 320, 100),
        (10.0, 0, 200, 100), (10.0, 1, 250, 50),
    ]))
    assert choice["lambda_star"] == 5.0 and choice["runner_up"] == 1.0
    # paired differences seed by seed: 300 - 200 = 100 and 210 - 300 = -90
    assert choice["margin"] == pytest.approx(5.0)
    low, high = choice["margin_ci"]
    assert -90 <= low < 0 < high <= 100
    assert not choice["at_edge"]
    scores = choice["scores"]
    assert scores.loc[5.0, "score"] == pytest.approx(255.0)
    assert scores.loc[5.0, "score_std"] == pytest.approx(45.0)
    assert list(scores["seeds"]) == [2, 2, 2]


def test_a_choice_at_an_end_of_the_grid_asks_for_an_extension():
    low_end = W.choose_lambda(finals([(0.5, 0, 900, 900), (1.0, 0, 800, 800), (5.0, 0, 100, 100)]))
    assert low_end["lambda_star"] == 0.5 and low_end["at_edge"]
    high_end = W.choose_lambda(finals([(0.5, 0, 1, 1), (1.0, 0, 2, 2), (5.0, 0, 3, 3)]))
    assert high_end["lambda_star"] == 5.0 and high_end["at_edge"]
    with pytest.raises(ValueError, match="at least two"):
        W.choose_lambda(finals([(0.5, 0, 1, 1)]))


def test_lambda_runs_are_the_paper_lambda_study_for_each_seed(tmp_path):
    runs = W.lambda_runs("paper")
    assert len(runs) == len(W.LAMBDAS) * len(W.LAMBDA_SEEDS["paper"]) == 18
    seed0 = [s for s in runs if s.config.seed == 0]
    # seed 0 is the paper study's own lambda study: the same folders, reused
    assert [s.folder(tmp_path) for s in seed0] == [s.folder(tmp_path) for s in lambda_specs("paper")]
    assert all(s.config.ewc_anchor == "frozen" and s.config.tasks == ("nominal", "back") for s in runs)
    assert len({s.folder(tmp_path) for s in runs}) == len(runs)


def test_agent_runs_live_beside_the_paper_study_and_wait_for_lambda_star(tmp_path):
    waiting = W.agent_runs("paper", lambda_star=None)
    assert {s.config.algo for s in waiting} == {"ppo", "ppo-lag"}
    assert W.waiting_for_lambda(lambda_star=None) == ("ppo-ewc", "safe-ewc", "ppo-lag-ewc")
    assert all(s.folder(tmp_path).parts[-4] == "study" for s in waiting)  # where the grid keeps them
    chosen = W.agent_runs("paper", lambda_star=5.0)
    assert len(chosen) == len(W.AGENTS) * 2 * 5
    assert [s.config.algo for s in chosen[:10]] == ["ppo-ewc"] * 10  # stage by stage
    ewc = [s for s in chosen if s.config.algo in ("ppo-ewc", "safe-ewc", "ppo-lag-ewc")]
    assert all(s.config.ewc_anchor == "frozen" and s.config.ewc_lambda == 5.0 for s in ewc)
    # the frozen-anchor runs are other runs than the paper study's live ones
    paper = {config_hash(s.config) for s in study_specs("paper")}
    assert not paper & {config_hash(s.config) for s in chosen}
    with pytest.raises(ValueError, match="unknown agent 'cpo'"):
        W.agent_runs("paper", algos=("cpo",))


def test_lambda_star_is_what_the_rule_picks_from_the_committed_runs():
    from safecl.experiments import report

    specs = W.lambda_runs("paper")
    loaded = report.load_runs(specs, project_root() / "results" / "paper", finished_only=True)
    runs = W.final_returns([run for group in loaded.values() for run in group])
    if len(runs) < len(specs):
        assert W.LAMBDA_STAR is None, "lambda* is set before every lambda run has finished"
        return
    choice = W.choose_lambda(runs)
    assert not choice["at_edge"], "lambda* lies at an end of the grid: extend W.LAMBDAS"
    assert W.LAMBDA_STAR == choice["lambda_star"]


def test_grid_cli_runs_the_study_in_order_and_reports_what_waits(tmp_path, capsys):
    from safecl.cli import main
    from safecl.cli.common import UsageError

    assert main(["grid", "--profile", "smoke", "--study", "working-ewc", "--robots", "halfcheetah",
                 "--seeds", "0", "--results", str(tmp_path), "--status"]) in (None, 0)
    out = capsys.readouterr().out
    lines = [line.split()[0] for line in out.splitlines() if "missing" in line]
    assert lines[0] == "lambda/0.5" and lines[-2:] == ["halfcheetah/ppo/seed0", "halfcheetah/ppo-lag/seed0"]
    assert "ppo-ewc, safe-ewc, ppo-lag-ewc: the smoke profile's lambda* comes from its own" in out
    assert not any(tmp_path.iterdir())  # --status ran nothing
    for bad, message in ((["--set", "ewc_lambda=3"], "fixed by the working-ewc study"),
                         (["--sweep", "cost_limit=10,25"], "--sweep applies to the paper study"),
                         (["--algos", "cpo"], "unknown agent 'cpo'")):
        with pytest.raises((UsageError, SystemExit)) as caught:
            main(["grid", "--profile", "smoke", "--study", "working-ewc", "--results", str(tmp_path),
                  "--status", *bad])
        assert message in str(caught.value) + capsys.readouterr().err


def lambda_run(lam, seed, nominal, back, epochs=6, length=None):
    """A lambda-study log whose evaluation returns end at ``nominal`` and ``back`` and step by 1
    per epoch before that."""
    n = 2 * epochs
    steps = np.arange(1, n + 1)
    df = pd.DataFrame({
        C.EPOCH: steps, C.TOTAL_STEPS: 400 * steps,
        C.TASK_NAME: ["nominal"] * epochs + ["back"] * epochs,
        "Eval/nominal/EpRet": nominal - (n - steps), "Eval/back/EpRet": back - (n - steps),
    }).iloc[:length]
    cfg = {"tasks": ["nominal", "back"], "steps_per_task": 400 * epochs, "steps_per_epoch": 400,
           "schedule": {"tasks": ["nominal", "back"], "steps_per_task": 400 * epochs},
           "ewc_lambda": lam, "seed": seed}
    return M.Run(progress=df, config=cfg, name=f"{lam} {seed}")


def test_final_returns_average_the_last_epochs_and_skip_unfinished_runs():
    runs = [lambda_run(1.0, 0, 100, 50), lambda_run(1.0, 1, 300, 70), lambda_run(5.0, 0, 10, 10, length=9)]
    finals = W.final_returns(runs)
    # the last five epochs end at the final value and step by one: mean final - 2
    assert finals.to_dict("records") == [
        {"lambda": 1.0, "seed": 0, "nominal": 98.0, "back": 48.0},
        {"lambda": 1.0, "seed": 1, "nominal": 298.0, "back": 68.0}]
    means = W.seed_mean_runs(runs)
    assert list(means[1.0].progress["Eval/nominal/EpRet"])[-1] == 200.0
    assert len(means[5.0].progress) == 9


def test_differences_in_words_name_only_the_cells_told_apart():
    cells = pd.DataFrame([
        {"metric": "Total Cost", "task": "nominal", "difference": -150.4, "same": False},
        {"metric": "Total Cost", "task": "back", "difference": 12.0, "same": True},
        {"metric": "Forget %", "task": "nominal", "difference": -17.1, "same": False},
        {"metric": "Forget %", "task": "front", "difference": 435.7, "same": False},
        {"metric": "Final Reward", "task": "back", "difference": 3.0, "same": True},
    ])
    assert W.differences_in_words(cells) == (
        "Total Cost lower on nominal (-150); Forget % higher on front (+436) and lower on nominal (-17); "
        "Final Reward not told apart on any task")


def test_control_in_words_counts_the_cells_and_names_those_told_apart():
    cells = pd.DataFrame([
        {"metric": "Total Cost", "task": "nominal", "difference": 812.0, "same": False, "seeds": "5/2"},
        {"metric": "Total Cost", "task": "back", "difference": -3.0, "same": True, "seeds": "5/2"},
        {"metric": "Final Reward", "task": "back", "difference": 40.0, "same": True, "seeds": "5/2"},
    ])
    assert W.control_in_words(cells) == (
        "5 seeds of the authors' PPO+EWC, 2 of PPO; 2 of 3 cells cannot be told apart; the authors' "
        "PPO+EWC minus PPO where the 95% interval excludes 0: Total Cost higher on nominal (+812); "
        "Final Reward not told apart on any task")


def _table_run(total_cost: float, final_reward: float, seed: int) -> M.Run:
    """A run whose per-task metrics are fixed (the metrics are stubbed below)."""
    return M.Run(progress=pd.DataFrame(), config={"seed": seed, "tc": total_cost, "fr": final_reward},
                 name=f"seed {seed}")


def test_cell_differences_test_the_table_as_one_by_permutation(monkeypatch):
    def metrics(run, convention="paper"):
        return {t: {"total_cost": run.config["tc"] + i, "final_reward": run.config["fr"]}
                for i, t in enumerate(("nominal", "back", "front"))}
    monkeypatch.setattr(M, "task_metrics", metrics)
    a = [_table_run(100.0 + s, 10.0 + s, s) for s in range(5)]
    same = W.cell_differences(a, [_table_run(101.0 + s, 14.0 - s, s) for s in range(5)],
                              metrics=("total_cost", "final_reward"))
    assert len(same) == 6 and same.attrs["permutation"].exact and same.attrs["permutation"].splits == 252
    assert same.attrs["permutation"].p_value > 0.2  # a shift of 1 on a spread of 1.6
    words = W.family_in_words(same.attrs["permutation"], same)
    assert "over its 6 cells, against all 252 splits" in words and "consistent with one agent" in words
    apart = W.cell_differences(a, [_table_run(900.0 + s, 12.0 - s, s) for s in range(5)],
                               metrics=("total_cost", "final_reward"))
    # Total Cost is separated on every task: the two extreme splits of 252
    assert list(apart["p (max-T)"][:3]) == pytest.approx([2 / 252] * 3)
    assert apart.attrs["permutation"].p_value == pytest.approx(2 / 252)
    assert W.family_in_words(apart.attrs["permutation"], apart).endswith(
        "gives p = 0.01: they differ, on 3 cells after the adjustment")
    assert W.control_in_words(apart).endswith(W.family_in_words(apart.attrs["permutation"], apart))


def test_mean_difference_and_its_interval_by_hand():
    rng = np.random.default_rng(0)
    # every resample of a constant side is that constant: the interval is the point 1
    assert W.mean_difference(np.array([1.0, 1.0, 1.0]), np.zeros(3), rng) == (1.0, 1.0, 1.0, False)
    # {0, 2} resampled: means 0, 1, 2 -> an interval from -1 to 1 around the difference 0
    difference, low, high, same = W.mean_difference(np.array([0.0, 2.0]), np.array([1.0, 1.0]), rng)
    assert (difference, low, high, same) == (0.0, -1.0, 1.0, True)
    # one seed on a side: no interval, and nothing told apart
    difference, low, high, same = W.mean_difference(np.array([5.0]), np.array([1.0, 2.0]), rng)
    assert difference == 3.5 and np.isnan(low) and np.isnan(high) and same
    assert W.seed_counts(pd.DataFrame({"seeds": ["5/4"]})) == "5 seeds with the working EWC, 4 with the authors'"
    assert W.seed_counts(pd.DataFrame({"seeds": ["1/5"]})) == "1 seed with the working EWC, 5 with the authors'"


def test_plasticity_in_words_puts_the_working_ewc_beside_the_authors():
    table = pd.DataFrame([
        {"agent": f"PPO+EWC, {W.AUTHORS_EWC}", "std_first_anchor": 0.47, "std_end": 0.12,
         "kl_first_visit": 0.02, "kl_after": 0.0238, "passes_after": 9.25, "seeds": 5},
        {"agent": f"PPO+EWC, {W.WORKING_EWC}", "std_first_anchor": 0.474, "std_end": 0.473,
         "kl_first_visit": 0.02, "kl_after": 0.0077, "passes_after": 38.77, "seeds": 5},
    ])
    assert W.plasticity_in_words(table, "PPO+EWC", 40) == (
        "with the working EWC, PPO+EWC's policy std is 0.47 when the first anchor is set and 0.47 at "
        "the end (with the authors' EWC 0.47 and 0.12); after its first task an update moves the "
        "policy by a mean KL of 0.0077 (authors' 0.0238), and PPO makes 38.8 of its at most 40 passes "
        "an epoch (authors' 9.2): the KL early stop seldom ends them")
    assert W.plasticity_in_words(table.iloc[:1], "PPO+EWC", 40) is None
    assert W.plasticity_in_words(table, "Safe EWC", 40) is None


def test_reach_in_words_says_which_lambdas_allow_the_authors_move_of_the_log_std():
    table = pd.DataFrame([{"agent": f"PPO+EWC, {W.AUTHORS_EWC}", "std_first_anchor": 0.47, "std_end": 0.12}])
    # move ln(0.47 / 0.12) = 1.365; sqrt(2) / (4 * 1.365) = 0.259; reach at 5: 0.0707, 0.0236 with 3
    assert W.reach_in_words(table, "PPO+EWC", (0.5, 1.0, 5.0), 5.0, 3) == (
        "the authors' PPO+EWC moves its log-std by 1.37 after its first task (the log of its mean "
        "std's ratio); a working penalty forbids that move at any lambda above 0.26 (no lambda of the "
        "grid allows it): at lambda* = 5 the log-std cannot settle further than 0.071 from one anchor, "
        "0.024 once each of the 3 tasks has one")
    assert "(of the grid, only lambda = 0.01, 0.1 allow it)" in W.reach_in_words(table, "PPO+EWC", (0.01, 0.1, 1.0), 0.1, 3)
    assert W.reach_in_words(table, "Safe EWC", (0.5,), 5.0, 3) is None
    wider = table.assign(std_end=0.5)  # a std that grew: no move for the bound to forbid
    assert W.reach_in_words(wider, "PPO+EWC", (0.5,), 5.0, 3) is None


def test_every_row_has_its_own_colour_and_the_working_ewc_its_algorithms():
    from safecl.algorithms import ALGORITHMS

    assert set(W.ROW_COLOURS) == set(W.ROWS_LABELS)
    assert len(set(W.ROW_COLOURS.values())) == len(W.ROWS)
    for label, algo, _ in W.ROWS:
        if not label.endswith(W.AUTHORS_EWC):
            assert W.ROW_COLOURS[label] == ALGORITHMS[algo].colour
    assert W._greyed("#000000") == "#464646" and W._greyed("#ffffff", weight=1.0) == "#808080"


def test_the_grid_forks_ppo_lag_ewc_from_the_ppo_lag_run_whose_first_epochs_it_shares(tmp_path):
    import json

    from safecl.experiments.backends import run_grid

    assert W.FORKS == {"ppo-lag-ewc": "ppo-lag"}
    lag, ewc = W.agent_runs("smoke", ("halfcheetah",), ("ppo-lag", "ppo-lag-ewc"), (0,), lambda_star=5.0)
    assert lag.config.keep_checkpoint == lag.config.epochs_per_task - 1 and ewc.fork_from == lag
    assert lag.hash == config_hash(lag.config.replace(keep_checkpoint=None))  # outputs, not identity
    lines = []
    outcomes = run_grid([lag, ewc], tmp_path, max_parallel=1, report=lines.append)
    assert [o.state for o in outcomes] == ["finished", "finished"]
    assert f"{ewc.name}: forked from {lag.name} at epoch {lag.config.keep_checkpoint}" in lines
    forked = json.loads((ewc.folder(tmp_path) / "config.json").read_text())["forked_from"]
    assert forked["config_hash"] == lag.hash and forked["epoch"] == lag.config.keep_checkpoint
    # a second grid finds both finished and forks nothing
    lines.clear()
    assert [o.state for o in run_grid([lag, ewc], tmp_path, report=lines.append)] == ["cached", "cached"]
    assert not any("forked" in line for line in lines)


def test_first_epochs_agree_counts_the_shared_seeds_whose_first_return_is_the_same():
    def run(seed, first, *rest):
        df = pd.DataFrame({C.RETURN: [first, *rest]})
        return M.Run(progress=df, config={"seed": seed})

    a = [run(0, -638.79, 5.0), run(1, -600.0, 7.0), run(2, float("nan")), run(3, 1.0)]
    b = [run(0, -647.35, 5.0), run(1, -600.0, 9.0), run(2, float("nan")), run(4, 1.0)]
    # seed 0 parts in its first epoch, seed 1 later; seed 2 logged no episode, 3 and 4 are unpaired
    assert W.first_epochs_agree(a, b) == (1, 2)
    assert W.first_epochs_agree(a, []) == (0, 0)
