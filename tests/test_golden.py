"""Golden progress logs: every agent on every compute path trains to the log it trained to before.

The safety net for refactoring the training code: each golden run (``golden_runs.py``: the
smoke profile cut to two one-epoch tasks, so that a task boundary with its Fisher and its
evaluations is crossed) is trained again and its progress log, timing columns aside, must be the
golden file ``tests/golden/<robot>-<algo>-<path>.csv`` exactly.

Exact, not within a tolerance, because a run is deterministic for its config on one machine on
every path (each was run twice, in two processes, and gave the same log bit for bit), and no
tolerance would mean anything across paths: the fast and compiled paths compute the same maths
as the plain one to float rounding, but a 1e-7 difference in an action grows through the
dynamics to O(1) within a few dozen steps, so a fast run's log and a plain run's part after the
first steps (tests/fast/test_fast_path.py and tests/training/test_train.py hold the pieces of the paths
to each other within float tolerance instead). So each path has its own golden files, and across
paths only what no rounding touches is compared: the columns, the schedule, and HalfCheetah's
time-limit episodes.

The golden files are bound to the platform that wrote them (``tests/golden/platform.json``):
elsewhere those rounding-free parts are still compared and the exact comparison is skipped, with
the reason. ``scripts/regen_golden.py --force`` rewrites them, for an intended change of results.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from golden_runs import (
    GOLDEN_DIR,
    GOLDEN_RUNS,
    PATHS,
    PLATFORM_FILE,
    STRUCTURE_COLUMNS,
    TIME_LIMIT_COLUMNS,
    deterministic_rows,
    differences,
    platform_fingerprint,
    read_golden,
    recorded_platform,
    train_golden,
)
from safecl import columns as C
from safecl.algorithms import ALGORITHM_NAMES

ROOT = Path(__file__).resolve().parents[1]
EWC_ALGOS = ("ppo-ewc", "safe-ewc", "ppo-lag-ewc", "cpo-ewc")


def _report(diffs: list[str], limit: int = 20) -> str:
    more = f"\n... and {len(diffs) - limit} more" if len(diffs) > limit else ""
    return "\n".join(diffs[:limit]) + more


def _rounding_free(run) -> tuple[str, ...]:
    return STRUCTURE_COLUMNS + (TIME_LIMIT_COLUMNS if run.robot == "halfcheetah" else ())


@pytest.mark.parametrize("run", [
    pytest.param(run, id=run.name, marks=[pytest.mark.slow] if run.path == "compiled" else [])
    for run in GOLDEN_RUNS
])
def test_a_golden_run_trains_to_its_golden_log(run, tmp_path):
    """Compiled runs are slow (tens of seconds of compilation before the first one)."""
    golden = read_golden(run)
    got = deterministic_rows(train_golden(run, tmp_path / "run"))
    diffs = differences(golden, got, columns=_rounding_free(run))
    assert not diffs, f"{run.name}: the schedule or the columns changed:\n{_report(diffs)}"
    if recorded_platform() != platform_fingerprint():
        pytest.skip(f"exact comparison skipped: {PLATFORM_FILE.name} records another platform "
                    "(packages or CPU features); the golden logs are exact on theirs only")
    diffs = differences(golden, got)
    assert not diffs, (f"{run.name} no longer trains to {run.file.name} (regenerate with "
                       f"scripts/regen_golden.py only for an intended change):\n{_report(diffs)}")


def test_every_golden_run_has_its_file_and_no_other_file_is_there():
    assert PLATFORM_FILE.is_file()
    assert sorted(p.name for p in GOLDEN_DIR.glob("*.csv")) == sorted(r.file.name for r in GOLDEN_RUNS)
    assert {r.path for r in GOLDEN_RUNS if r.robot == "halfcheetah"} == set(PATHS)
    assert {r.algo for r in GOLDEN_RUNS if r.robot == "halfcheetah"} == set(ALGORITHM_NAMES)


@pytest.mark.parametrize("algo", ALGORITHM_NAMES)
def test_the_paths_golden_logs_agree_where_no_rounding_reaches(algo):
    """Same columns, same schedule, same time-limit episodes on the plain, fast and compiled
    paths; and different numbers (each path has its own golden log for a reason; a compiled log
    equal to the fast one would mean that compilation fell back to eager when it was written)."""
    plain, *others = [r for r in GOLDEN_RUNS if r.robot == "halfcheetah" and r.algo == algo]
    assert plain.path == "plain" and [r.path for r in others] == ["fast", "compiled"]
    reference = read_golden(plain)
    for run in others:
        log = read_golden(run)
        diffs = differences(reference, log, columns=_rounding_free(run))
        assert not diffs, f"{run.name} against {plain.name}:\n{_report(diffs)}"
        assert differences(reference, log), f"{run.name} is {plain.name} bit for bit"
    fast, compiled = map(read_golden, others)
    assert differences(fast, compiled), "the compiled golden log is the fast one: written eagerly?"


@pytest.mark.parametrize("run", GOLDEN_RUNS, ids=lambda r: r.name)
def test_a_golden_log_shows_what_the_golden_runs_are_for(run):
    """Two epochs, one per task; an evaluation on both tasks at each boundary; costs paid; and
    for the EWC agents no penalty before the first boundary and a penalty after it."""
    header, *rows = read_golden(run)
    col = {name: [row[i] for row in rows] for i, name in enumerate(header)}
    assert col[C.TASK_NAME] == ["nominal", "back"] and col[C.EPOCH] == ["1", "2"]
    for task in ("nominal", "back"):
        assert all(v != "nan" for v in col[f"Eval/{task}/EpRet"]), task
    assert max(map(float, col[C.COST])) > 25  # above the cost limit in an epoch
    assert not any(name.startswith("Time/") for name in header)
    if run.algo in EWC_ALGOS:
        assert float(col[C.LOSS_EWC][0]) == 0 and float(col[C.LOSS_EWC][1]) > 0
    if run.algo == "safe-ewc":  # trains on r - 5 c
        assert float(col[C.RETURN_SHAPED][1]) < float(col[C.RETURN][1])


def test_regeneration_refuses_to_overwrite_without_force(capsys):
    spec = importlib.util.spec_from_file_location("regen_golden", ROOT / "scripts" / "regen_golden.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    target = GOLDEN_RUNS[0].file
    before = target.read_bytes()
    assert script.main(["--only", GOLDEN_RUNS[0].name]) == 2
    assert "without --force" in capsys.readouterr().err
    assert target.read_bytes() == before
    with pytest.raises(SystemExit):
        script.main(["--only", "no-such-run"])
