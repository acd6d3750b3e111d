"""The registry names every study the grid, the book and the chapters use."""

from __future__ import annotations

import pytest

from safecl.book import chapters
from safecl.studies import ewc_frontier as F
from safecl.studies import working_ewc as W
from safecl.studies import STUDIES, get_study, write_choice
from safecl.studies.choices import make_choice


def test_every_chapter_reads_registered_studies_and_the_book_trains_them_all():
    named = {name for job in chapters.notebook_jobs("smoke") for name in job.studies}
    assert named <= set(STUDIES)
    assert chapters.book_studies("smoke") == tuple(STUDIES)  # the paper study comes via reads


def test_the_working_ewc_agents_wait_for_lambda_star_and_train_at_the_recorded_one(tmp_path):
    study = get_study("working-ewc")
    waiting = study.stage_runs("paper", tmp_path)
    assert len(waiting["lambda"]) == len(W.LAMBDAS) * 3
    assert {s.config.algo for s in waiting["agents"]} == {"ppo", "ppo-lag"}
    write_choice(tmp_path, make_choice("working-ewc", 25.0, "r", (), {}))
    chosen = study.stage_runs("paper", tmp_path)["agents"]
    ewc = [s for s in chosen if s.config.algo in ("ppo-ewc", "safe-ewc", "ppo-lag-ewc")]
    assert len(ewc) == 3 * 2 * 5 and {s.config.ewc_lambda for s in ewc} == {25.0}


def test_the_frontier_and_the_paper_study_list_what_their_modules_define(tmp_path):
    frontier = get_study("ewc-frontier").stage_runs("paper", tmp_path)
    assert [s.hash for s in frontier["points"]] == [s.hash for s in F.frontier_runs("paper")]
    assert [s.hash for s in frontier["references"]] == [s.hash for s in F.reference_runs("paper")]
    assert frontier["agents"] == []  # it waits for the choice, which tmp_path has not
    paper = get_study("paper").stage_runs("paper", tmp_path)
    assert len(paper["study"]) == 30 and len(paper["lambda"]) == 6


def test_an_unknown_study_is_one_line_naming_the_others():
    with pytest.raises(ValueError, match="unknown study 'nope'; choose from paper, working-ewc, ewc-frontier, followup"):
        get_study("nope")
