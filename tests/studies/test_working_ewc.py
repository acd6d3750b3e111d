"""The working-ewc study: its runs, where they live, and the rule that chooses lambda*."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from safecl import columns as C
from safecl import metrics as M
from safecl.identity import config_hash
from safecl.studies import working_ewc as W
from safecl.grid.specs import lambda_specs, study_specs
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


def test_the_committed_lambda_star_is_what_the_rule_picks_from_the_committed_runs():
    """results/paper/choices/working-ewc.json holds the rule's choice from the committed lambda
    runs, its inputs and its details; the value is pinned, since the book's prose reads it."""
    from safecl.studies import get_study

    study, results = get_study("working-ewc"), project_root() / "results" / "paper"
    made, complete = study.decide("paper", results)
    recorded = study.recorded_choice(results)
    if not complete:
        assert recorded is None, "lambda* is recorded before every lambda run has finished"
        return
    assert not made.details["at_edge"], "lambda* lies at an end of the grid: extend W.LAMBDAS"
    assert recorded == made
    assert recorded.value == 5.0 and len(recorded.runs) == len(W.lambda_runs("paper"))


def test_grid_cli_runs_the_study_in_order_and_reports_what_waits(tmp_path, capsys):
    from safecl.cli import main
    from safecl.cli.common import UsageError

    assert main(["grid", "--profile", "smoke", "--study", "working-ewc", "--robots", "halfcheetah",
                 "--seeds", "0", "--results", str(tmp_path), "--status"]) in (None, 0)
    out = capsys.readouterr().out
    lines = [line.split()[0] for line in out.splitlines() if "missing" in line]
    assert lines[0] == "lambda/0.5" and lines[-2:] == ["halfcheetah/ppo/seed0", "halfcheetah/ppo-lag/seed0"]
    assert "working-ewc: no choice yet: the rule waits for every run of the lambda stage, and the agents" in out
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


def test_every_row_has_its_algorithms_colour_and_its_own_look():
    from safecl.algorithms import ALGORITHMS
    from safecl.reporting.palette import agent_style

    assert set(W.ROW_COLOURS) == set(W.ROWS_LABELS)
    for label, algo, _ in W.ROWS:
        assert W.ROW_COLOURS[label] == ALGORITHMS[algo].colour
    # one agent's two EWC variants share the hue and part by line style
    looks = {(W.ROW_COLOURS[label], agent_style(label)["linestyle"]) for label in W.ROWS_LABELS}
    assert len(looks) == len(W.ROWS)


def test_the_grid_forks_ppo_lag_ewc_from_the_ppo_lag_run_whose_first_epochs_it_shares(tmp_path):
    import json

    from safecl.grid.backends import run_grid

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
