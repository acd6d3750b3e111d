"""`make book`'s options: which profiles it trains by default, and bad values refused."""

from __future__ import annotations

import pytest

from safecl.experiments.book import main, resolve_train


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


def test_the_table_of_contents_lists_every_chapter_the_book_executes():
    import yaml

    from safecl.experiments.book import notebook_jobs
    from safecl.paths import project_root

    toc = yaml.safe_load((project_root() / "_toc.yml").read_text())
    listed = [c["file"] for part in toc["parts"] for c in part["chapters"]]
    generated = {f"book/generated/{job.output}" for job in notebook_jobs("smoke")}
    assert generated <= set(listed), f"executed but not in _toc.yml: {sorted(generated - set(listed))}"
    for name in listed:
        if name.startswith("book/generated/"):
            assert name in generated, f"{name} is in _toc.yml but no notebook job writes it"
        else:
            assert (project_root() / f"{name}.md").exists(), f"{name} is in _toc.yml but missing"
