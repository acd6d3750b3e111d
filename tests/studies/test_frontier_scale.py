"""The EWC frontier's second stage: the chosen EWC on the paper's sequence, the Ant pilot's gate
and criterion, and Ant in full only once the pilot learns."""

from __future__ import annotations

import math

import pytest

from safecl.grid.specs import study_specs
from safecl.studies import frontier_scale as FS
from safecl.studies import get_study, write_choice
from safecl.studies import working_ewc as W
from safecl.studies.choices import make_choice

CHOICE = ["normaliser-anchored", 0.01]


def test_the_stage_waits_for_the_frontiers_choice_and_trains_at_the_recorded_one(tmp_path):
    study = get_study("ewc-frontier")
    assert study.stage_runs("paper", tmp_path)["agents"] == []
    write_choice(tmp_path, make_choice("ewc-frontier", CHOICE, "r", (), {}))
    specs = study.stage_runs("paper", tmp_path)["agents"]
    # HalfCheetah PPO+EWC x 5, the Ant pilot x 3, HalfCheetah Safe EWC x 5: nothing more until
    # the pilot has finished
    assert [(s.config.robot, s.config.algo) for s in specs] == (
        [("halfcheetah", "ppo-ewc")] * 5 + [("ant", "ppo-ewc")] * 3 + [("halfcheetah", "safe-ewc")] * 5)
    for spec in specs:
        c = spec.config
        assert (c.ewc_lambda, c.ewc_anchor, c.obs_normalizer) == (0.01, "frozen", "frozen-after-first-visit")
        assert c.tasks == study_specs("paper")[0].config.tasks  # the paper's 8 visits
        assert c.ewc_learned_return == (FS.ANT_LEARNED_RETURN if c.robot == "ant" else None)
    # a different point from the working-EWC study's near-frozen runs: their folders stay theirs
    near_frozen = {s.hash for s in W.agent_runs("paper", lambda_star=5.0)}
    assert not near_frozen & {s.hash for s in specs}


def test_the_pilots_yardstick_is_the_working_ewc_studys_ppo():
    ppo = {s.hash for s in W.agent_runs("paper", algos=("ppo",), lambda_star=None) if s.config.robot == "ant"}
    assert {s.hash for s in FS.pilot_controls("paper")} <= ppo


@pytest.mark.parametrize("pilot, control, verdict", [
    ((2600.0, 2600.0, 2600.0), (5000.0, 5200.0, 5400.0), True),   # 2600 >= 0.5 x 5200
    ((2599.0, 2599.0, 2599.0), (5000.0, 5200.0, 5400.0), False),
    ((88.0, 494.0, 574.0), (4292.0, 5410.0, 5642.0), False),       # the near-frozen EWC
])
def test_the_pilot_learns_at_half_of_ppos_final_nominal_return(pilot, control, verdict):
    out = FS.learns(pilot, control)
    assert out["learns"] is verdict
    assert out["bar"] == pytest.approx(FS.PILOT_SHARE * sum(control) / 3)


def test_ant_in_full_joins_only_once_the_pilot_learns(tmp_path, monkeypatch):
    write_choice(tmp_path, make_choice("ewc-frontier", CHOICE, "r", (), {}))
    study = get_study("ewc-frontier")
    monkeypatch.setattr(FS, "pilot_verdict", lambda *a, **k: {"learns": False})
    assert len(study.stage_runs("paper", tmp_path)["agents"]) == 13
    monkeypatch.setattr(FS, "pilot_verdict", lambda *a, **k: {"learns": True})
    specs = study.stage_runs("paper", tmp_path)["agents"]
    rest = [(s.config.algo, s.config.seed) for s in specs[13:]]
    assert rest == [("ppo-ewc", 3), ("ppo-ewc", 4)] + [("safe-ewc", k) for k in range(5)]
    assert all(s.config.robot == "ant" and s.config.ewc_learned_return == FS.ANT_LEARNED_RETURN
               for s in specs[13:])


def test_seeds_select_the_pilots_runs_too(tmp_path, monkeypatch):
    write_choice(tmp_path, make_choice("ewc-frontier", CHOICE, "r", (), {}))
    monkeypatch.setattr(FS, "pilot_verdict", lambda *a, **k: {"learns": True})
    specs = FS.agent_runs("paper", CHOICE, tmp_path, seeds=(1, 3))
    assert [(s.config.robot, s.config.algo, s.config.seed) for s in specs] == [
        ("halfcheetah", "ppo-ewc", 1), ("halfcheetah", "ppo-ewc", 3), ("ant", "ppo-ewc", 1),
        ("halfcheetah", "safe-ewc", 1), ("halfcheetah", "safe-ewc", 3), ("ant", "ppo-ewc", 3),
        ("ant", "safe-ewc", 1), ("ant", "safe-ewc", 3)]


def test_a_runs_final_nominal_return_is_its_last_evaluation():
    import pandas as pd

    from safecl import columns as C
    from safecl.metrics import Run

    log = pd.DataFrame({C.eval_return_column("nominal"): [float("nan"), 10.0, float("nan"), 30.0]})
    assert FS.final_nominal(Run(progress=log, config={}, name="r")) == 30.0
    assert math.isnan(FS.final_nominal(Run(progress=log.iloc[:3], config={}, name="r")))  # not the 10
