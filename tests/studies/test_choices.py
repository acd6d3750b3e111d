"""A study's choice file: written once, read back equal, a broken one named in one line."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from safecl.studies.choices import choice_path, make_choice, read_choice, write_choice


def test_a_choice_reads_back_equal_with_its_tables_and_nan(tmp_path):
    scores = pd.DataFrame({"score": [1.5, 2.5]}, index=pd.Index([0.5, 5.0], name="lambda"))
    made = make_choice("study-a", 5.0, "rule.fn", ("abc", "def"),
                       {"scores": scores, "interval": (math.nan, 3.0), "point": ("arm", 0.1)})
    path = write_choice(tmp_path, made)
    assert path == choice_path(tmp_path, "study-a") == tmp_path / "choices" / "study-a.json"
    back = read_choice(tmp_path, "study-a")
    assert back.value == 5.0 and back.runs == ("abc", "def") and back.recorded
    assert back.details["point"] == ["arm", 0.1]
    assert math.isnan(back.details["interval"][0])
    assert back.table("scores").to_dict("list") == {"lambda": [0.5, 5.0], "score": [1.5, 2.5]}


def test_writing_the_same_choice_again_leaves_the_file_alone(tmp_path):
    made = make_choice("s", 1, "r", (), {})
    path = write_choice(tmp_path, made)
    stamp = path.stat().st_mtime_ns
    write_choice(tmp_path, made)
    assert path.stat().st_mtime_ns == stamp
    write_choice(tmp_path, make_choice("s", 2, "r", (), {}))
    assert read_choice(tmp_path, "s").value == 2


def test_no_file_is_no_choice_and_a_broken_one_is_named(tmp_path):
    assert read_choice(tmp_path, "s") is None
    path = choice_path(tmp_path, "s")
    path.parent.mkdir()
    path.write_text("{not json")
    with pytest.raises(ValueError, match=r"s\.json is not a study's choice .*delete it"):
        read_choice(tmp_path, "s")
