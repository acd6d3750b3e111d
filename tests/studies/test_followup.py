"""The follow-up study: its agents' configs, the working CF-EWC waiting for the frontier's choice."""

from __future__ import annotations

import pytest

from safecl.followup import TUNED_LAMBDA
from safecl.grid.specs import study_specs
from safecl.studies import followup as FU
from safecl.studies import frontier_scale as FS
from safecl.studies import get_study, write_choice
from safecl.studies.choices import make_choice


def test_the_study_trains_its_rows_robot_by_robot_and_the_working_cf_ewc_waits(tmp_path):
    study = get_study("followup")
    waiting = study.runs("paper", tmp_path)
    rows = [s.name.split("/")[2] for s in waiting]
    assert rows == ["cppo-pid"] * 5 + ["cf-ewc-authors"] * 5 + ["replay-ppo"] * 5 + ["cppo-pid"] * 5 + ["cf-ewc-authors"] * 5
    assert [s.config.robot for s in waiting] == ["halfcheetah"] * 15 + ["ant"] * 10
    write_choice(tmp_path, make_choice("ewc-frontier", ["today", 0.003], "r", (), {}))
    chosen = [s for s in study.runs("paper", tmp_path) if "/cf-ewc-working/" in s.name]
    assert len(chosen) == 10
    for spec in chosen:
        c = spec.config
        assert (c.algo, c.ewc_fisher, c.ewc_anchor, c.ewc_lambda) == ("ppo-ewc", "cost-weighted", "frozen", 0.003)
        assert c.ewc_learned_return == (FS.ANT_LEARNED_RETURN if c.robot == "ant" else None)


def test_the_authors_cf_ewc_is_their_agent():
    for robot in ("halfcheetah", "ant"):
        (spec, *_) = FU.row_runs("paper", robot, "cf-ewc-authors", None)
        c = spec.config
        assert (c.ewc_fisher, c.ewc_anchor, c.ewc_lambda) == ("cost-weighted", "live", TUNED_LAMBDA[robot][0])
        # everything else is the paper study's PPO+EWC: only the Fisher and lambda differ
        (paper,) = study_specs("paper", (robot,), ("ppo-ewc",), (c.seed,))
        assert c.replace(ewc_fisher="uniform", ewc_lambda=paper.config.ewc_lambda) == paper.config


def test_shared_agents_share_their_runs_and_replay_is_halfcheetahs():
    assert {s.hash for s in FU.row_runs("paper", "ant", "cppo-pid", None)} == {
        s.hash for s in study_specs("paper", ("ant",), ("cppo-pid",))}
    assert FU.row_runs("paper", "ant", "replay-ppo", None) == []
    with pytest.raises(ValueError, match="unknown row 'sac'"):
        FU.row_runs("paper", "ant", "sac", None)


def test_the_chapters_rows_are_the_studys_runs_and_the_working_pair_shares_one_penalty():
    from safecl.analysis import followup as AF

    choice = ["today", 0.001]
    for robot in ("halfcheetah", "ant"):
        specs, labels = AF.our_specs("paper", robot, choice), AF.our_labels(choice, robot)
        assert set(specs) <= set(labels)
        assert {s.hash for s in specs["cf-ewc"]} == {s.hash for s in FU.row_runs("paper", robot, "cf-ewc-authors", choice)}
        cf, ppo = (specs[key][0].config for key in AF.WORKING)
        # the pair differs in the Fisher only, so their difference is the cost weighting's
        assert cf.replace(ewc_fisher="uniform") == ppo
        assert ("learned-task gate" in labels["cf-ewc-working"]) is (robot == "ant")
    assert "replay" not in AF.our_specs("paper", "ant", choice)
    assert not set(AF.WORKING) & set(AF.our_specs("paper", "halfcheetah", None))
