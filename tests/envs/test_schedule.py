"""TaskSchedule: the paper preset, parsing, queries, validation, and a property test."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safecl.envs import TaskSchedule


def test_paper_preset():
    s = TaskSchedule.paper()
    assert s.sequence == (
        "nominal", "back", "nominal", "front", "back", "nominal", "front", "nominal"
    )
    assert s.total_steps == 8_000_000
    assert s.boundaries == tuple(1_000_000 * k for k in range(1, 9))
    assert s.tasks == ("nominal", "back", "front")
    assert [len(s.visits(t)) for t in s.tasks] == [4, 2, 2]
    assert s.visits("back") == [(1_000_000, 2_000_000), (4_000_000, 5_000_000)]
    assert s.visits("left") == []
    assert s.task_at(0) == "nominal" and s.task_at(999_999) == "nominal"
    assert s.task_at(1_000_000) == "back"
    assert s.visit_at(5_500_000) == ("nominal", 2)
    assert s.visit_at(7_999_999) == ("nominal", 3)
    assert s.index_at(3_000_000) == 3
    assert s.segments()[4] == (4_000_000, 5_000_000, "back", 1)


def test_parse_and_json_round_trip():
    s = TaskSchedule.parse(" nominal, back ,nominal", steps_per_task=1000)
    assert s.sequence == ("nominal", "back", "nominal") and s.steps == (1000, 1000, 1000)
    per_visit = TaskSchedule.parse("nominal,back", steps_per_task=(10, 30))
    assert per_visit.boundaries == (10, 40) and per_visit.task_at(39) == "back"
    text = json.dumps(per_visit.to_dict())
    assert TaskSchedule.from_dict(json.loads(text)) == per_visit
    assert hash(per_visit) == hash(TaskSchedule(["nominal", "back"], [10, 30]))


def test_validation_errors_name_the_problem():
    with pytest.raises(ValueError, match="empty"):
        TaskSchedule.parse("", 10)
    with pytest.raises(ValueError, match="entry 1 .* is empty"):
        TaskSchedule.parse("nominal,,back", 10)
    with pytest.raises(ValueError, match="empty"):
        TaskSchedule([], 10)
    with pytest.raises(ValueError, match=r"steps\[0\] = 0.*positive"):
        TaskSchedule(["nominal"], 0)
    with pytest.raises(ValueError, match=r"steps\[1\] = -5"):
        TaskSchedule(["nominal", "back"], [5, -5])
    with pytest.raises(ValueError, match="2 entries for 3 visits"):
        TaskSchedule.parse("a,b,c", (1, 2))
    with pytest.raises(ValueError, match="an int or one int per visit"):
        TaskSchedule(["nominal"], 1.5)
    with pytest.raises(ValueError, match="positive integers"):
        TaskSchedule(["nominal"], [2.0])
    with pytest.raises(ValueError, match="parse"):
        TaskSchedule("nominal,back", 10)
    with pytest.raises(ValueError, match="unknown task.*'left'.*valid tasks: nominal, back, front"):
        TaskSchedule.parse("nominal,left", 10, valid_tasks=("nominal", "back", "front"))
    assert TaskSchedule.paper().validate(["nominal", "back", "front"]) == TaskSchedule.paper()
    with pytest.raises(ValueError, match=r"\[0, 20\)"):
        TaskSchedule.parse("a,b", 10).task_at(20)
    with pytest.raises(ValueError, match="sequence"):
        TaskSchedule.from_dict({"tasks": []})


names = st.sampled_from(["nominal", "back", "front", "weak_motor"])
visits = st.lists(st.tuples(names, st.integers(min_value=1, max_value=50)), min_size=1, max_size=12)


@settings(max_examples=60, deadline=None)
@given(visits=visits, data=st.data())
def test_queries_agree_with_segments(visits, data):
    s = TaskSchedule([v[0] for v in visits], [v[1] for v in visits])
    segments = s.segments()
    assert segments[0][0] == 0 and segments[-1][1] == s.total_steps
    assert [end for _, end, _, _ in segments] == list(s.boundaries)
    for (_, end, _, _), (start, _, _, _) in zip(segments, segments[1:]):
        assert end == start  # contiguous
    for task in s.tasks:
        assert [v for _, _, t, v in segments if t == task] == list(range(len(s.visits(task))))
    step = data.draw(st.integers(min_value=0, max_value=s.total_steps - 1))
    i = s.index_at(step)
    start, end, task, visit = segments[i]
    assert start <= step < end
    assert s.task_at(step) == task and s.visit_at(step) == (task, visit)
    assert TaskSchedule.from_dict(s.to_dict()) == s
    assert s.tasks == tuple(dict.fromkeys(s.sequence))
