"""A study trains stage by stage, derives its choice between them, and opens for a chapter."""

from __future__ import annotations

from pathlib import Path

import pytest

from safecl.config import profile_config
from safecl.grid.specs import RunSpec
from safecl.runfolder import write_status
from safecl.studies import Rule, Stage, Study, read_choice


def _spec(name: str, seed: int, **fields) -> RunSpec:
    return RunSpec(name, profile_config("smoke", robot="halfcheetah", algo="ppo", seed=seed, **fields))


def _first(profile, results, seeds=(0, 1), **_):
    return [_spec(f"first/seed{s}", s) for s in seeds]


def _second(profile, results, seeds=(0, 1), **_):
    """Waits for the first stage's choice: trains at the chosen seed offset."""
    choice = read_choice(results, "toy")
    if choice is None:
        return []
    return [_spec(f"second/seed{s}", s, cost_limit=float(choice.value)) for s in seeds]


def _decide(specs, results):
    """The choice: how many runs finished, plus 10; nothing from fewer than two."""
    return (len(specs) + 10, {"seen": sorted(s.name for s in specs)}) if len(specs) >= 2 else None


TOY = Study("toy", "a toy study", (Stage("first", _first), Stage("second", _second)),
            rule=Rule("first", _decide, "tests.toy._decide"), selection=("seeds",))


def _finish(results: Path):
    """A ``run`` that marks each run finished, recording what it was given."""
    calls = []

    def run(specs):
        calls.append([s.name for s in specs])
        for spec in specs:
            folder = spec.folder(results)
            folder.mkdir(parents=True, exist_ok=True)
            write_status(folder, "finished", 1, 1, sittings=[])
        return [spec.name for spec in specs]
    return run, calls


def test_train_runs_the_stages_in_order_and_the_later_stage_sees_the_choice(tmp_path):
    run, calls = _finish(tmp_path)
    outcomes = TOY.train("smoke", tmp_path, run)
    assert calls == [["first/seed0", "first/seed1"], ["second/seed0", "second/seed1"]]
    assert outcomes == calls[0] + calls[1]
    choice = read_choice(tmp_path, "toy")
    assert choice.value == 12 and choice.recorded and choice.details == {"seen": ["first/seed0", "first/seed1"]}
    assert {s.config.cost_limit for s in TOY.stage_runs("smoke", tmp_path)["second"]} == {12.0}


def test_an_unfinished_rule_stage_records_no_choice_and_the_waiting_stage_stays_empty(tmp_path):
    calls = []
    TOY.train("smoke", tmp_path, lambda specs: calls.append(specs) or [])  # trains nothing
    assert len(calls) == 1 and read_choice(tmp_path, "toy") is None
    opened = TOY.open("smoke", tmp_path)
    assert opened.stages == {"first": _first("smoke", tmp_path), "second": []}
    assert opened.choice is None and opened.choice_value is None


def test_a_choice_from_part_of_the_runs_is_provisional_and_not_written(tmp_path):
    run, _ = _finish(tmp_path)
    run(_first("smoke", tmp_path, seeds=(0, 1)))
    opened = TOY.open("smoke", tmp_path, seeds=(0, 1, 2))  # seed 2 is missing
    assert opened.choice.value == 12 and not opened.choice.recorded
    assert opened.choice_value is None  # the stages that need a choice wait for a recorded one
    assert TOY.derive("smoke", tmp_path) is not None  # the study's own seeds (0, 1) are all there
    assert read_choice(tmp_path, "toy").value == 12


def test_selection_and_stages_restrict_what_trains(tmp_path):
    run, calls = _finish(tmp_path)
    TOY.train("smoke", tmp_path, run, stages=("first",), seeds=(3,))
    assert calls == [["first/seed3"]]
    with pytest.raises(ValueError, match="unknown stage 'third' of the toy study; choose from first, second"):
        TOY.stage_runs("smoke", tmp_path, stages=("third",))


def test_open_with_train_needs_a_runner(tmp_path):
    with pytest.raises(ValueError, match="needs a way to run"):
        TOY.open("smoke", tmp_path, train=True)


def test_the_count_of_a_study_and_its_banner(tmp_path):
    from safecl.studies.progress import study_progress

    run, _ = _finish(tmp_path)
    run(_first("smoke", tmp_path, seeds=(0,)))
    count = study_progress(TOY, "smoke", tmp_path)
    assert (count.total, count.finished, count.partial, count.missing) == (2, 1, 0, 1)
    assert count.waiting == ("second",) and not count.complete
    assert count.line() == ("1 of 2 runs finished (1 not started); the second stage waits for the "
                            "study's choice; 0.0 run-hours")
    assert 'class="admonition warning"' in count.banner() and "a toy study is unfinished" in count.banner()
    TOY.train("smoke", tmp_path, run)
    done = study_progress(TOY, "smoke", tmp_path)
    assert done.complete and done.total == 4 and done.banner() == ""
