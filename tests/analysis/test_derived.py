"""The derived-results cache: where a frame is kept, computed once, read back."""

import pandas as pd

from safecl.analysis import derived as DV


def test_a_frame_is_computed_once_then_read_back(tmp_path):
    run = tmp_path / "study" / "ant" / "ppo" / "seed0-abc"
    assert DV.derived_path(tmp_path, "kind", run) == tmp_path / "derived" / "kind" / "study" / "ant" / "ppo" / "seed0-abc.csv"
    assert DV.cached_frame(tmp_path, "kind", run) is None  # nothing computed unless asked
    calls = []

    def compute():
        calls.append(1)
        return pd.DataFrame({"x": [1.5, 2.0]})

    first = DV.cached_frame(tmp_path, "kind", run, compute)
    again = DV.cached_frame(tmp_path, "kind", run, compute)
    assert calls == [1] and again["x"].tolist() == [1.5, 2.0]
    pd.testing.assert_frame_equal(first, again)
    assert not list(tmp_path.rglob("*.tmp"))
