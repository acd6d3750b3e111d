"""`make book`'s options: which profiles it trains by default, and bad values refused."""

from __future__ import annotations

import pytest

from safecl.book.build import main, resolve_train


def test_auto_trains_the_small_profiles_but_never_the_paper_study():
    assert resolve_train("smoke", "auto") and resolve_train("quick", "auto")
    assert not resolve_train("paper", "auto")  # hours: made by `safecl grid --profile paper`
    assert resolve_train("paper", "yes") and not resolve_train("quick", "no")
    assert resolve_train("quick", True) is True
    with pytest.raises(ValueError, match="--train must be one of"):
        resolve_train("quick", "maybe")


def test_a_bad_profile_is_one_line_and_touches_nothing(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["--profile", "huge", "--results", str(tmp_path / "r")])
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().startswith("make book: error: unknown profile 'huge'")
    assert not (tmp_path / "r").exists()
