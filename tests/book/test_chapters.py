"""Each notebook is one entry of safecl.book.chapters: its parameters cell is the entry's
declaration, checks name the bad parameter, the book passes each notebook what it declares, and
_toc.yml lists exactly the pages the entries write."""

from __future__ import annotations

import ast
from pathlib import Path

import nbformat
import pytest

from safecl.book import chapters as CH
from safecl.book import parameters as PA
from safecl.paths import project_root

NOTEBOOKS = Path(__file__).resolve().parents[2] / "notebooks"


def _parameters_cell(name: str) -> list[tuple[str, object]]:
    notebook = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    cells = [c for c in notebook.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(cells) == 1, f"{name}: one parameters cell"
    return [(node.targets[0].id, ast.literal_eval(node.value))
            for node in ast.parse(cells[0].source).body]


def test_every_notebook_is_declared_and_its_cell_assigns_the_declared_defaults_in_order():
    assert sorted(CH.CHAPTERS) == sorted(p.stem for p in NOTEBOOKS.glob("*.ipynb"))
    for name in CH.CHAPTERS:
        assert _parameters_cell(name) == list(CH.defaults(name).items()), name


def test_every_notebook_checks_its_parameters_first():
    for name in CH.CHAPTERS:
        source = "".join(c.source for c in nbformat.read(NOTEBOOKS / f"{name}.ipynb", 4).cells)
        assert f'chapters.check("{name}", globals())' in source, name


def test_checks_name_the_bad_parameter():
    good = CH.defaults("results") | {"profile": "quick", "robot": "ant", "seeds": [0, 1]}
    CH.check("results", good)
    with pytest.raises(ValueError, match="parameter 'profile' must be one of"):
        CH.check("results", good | {"profile": "huge"})
    with pytest.raises(ValueError, match="parameter 'robot'"):
        CH.check("results", good | {"robot": "hopper"})
    with pytest.raises(TypeError, match="parameter 'max_parallel' must be int, got str '2'"):
        CH.check("results", good | {"max_parallel": "2"})
    with pytest.raises(TypeError, match="parameter 'train_missing' must be bool"):
        CH.check("results", good | {"train_missing": None})
    with pytest.raises(TypeError, match="parameter 'seed' must be int, got bool"):
        CH.check("watch", CH.defaults("watch") | {"seed": True})


def test_the_book_passes_each_notebook_only_what_it_declares():
    assert CH.takes("results", PA.RESULTS_DIR) and CH.takes("results", PA.REFERENCE_DIR)
    assert not CH.takes("validation", PA.RESULTS_DIR)  # its results_dir is always the paper study's
    assert CH.takes("validation", PA.REFERENCE_DIR) and not CH.takes("tasks", PA.TRAIN_MISSING)


def test_the_table_of_contents_lists_every_chapter_the_book_executes():
    import yaml

    toc = yaml.safe_load((project_root() / "_toc.yml").read_text())
    listed = [c["file"] for part in toc["parts"] for c in part["chapters"]]
    generated = {f"book/generated/{job.output}" for job in CH.notebook_jobs("smoke")}
    assert generated <= set(listed), f"executed but not in _toc.yml: {sorted(generated - set(listed))}"
    for name in listed:
        if name.startswith("book/generated/"):
            assert name in generated, f"{name} is in _toc.yml but no notebook job writes it"
        else:
            assert (project_root() / f"{name}.md").exists(), f"{name} is in _toc.yml but missing"


@pytest.mark.slow  # starts a Jupyter kernel
def test_a_new_chapter_is_a_notebook_and_one_entry_that_the_book_executes(tmp_path, monkeypatch):
    """The README's chapter recipe on a toy: a notebook whose tagged first cell assigns its
    parameters and whose runs come from one registry call, and one ``Chapter`` entry naming the
    study it reads; the book executes it with the parameters it declares, and not again while its
    inputs are unchanged. (The toy skips ``chapters.check``, which runs in the kernel and so needs
    the entry in ``safecl/book/chapters.py`` itself.)"""
    from safecl.book import build

    notebook = nbformat.v4.new_notebook(metadata={"kernelspec": {"name": "python3", "language": "python",
                                                                 "display_name": "Python 3"}})
    notebook.cells = [
        nbformat.v4.new_code_cell('profile = "smoke"\nresults_dir = None', metadata={"tags": ["parameters"]}),
        nbformat.v4.new_code_cell('from safecl import studies\n'
                                  'opened = studies.open_study("paper", profile, results_dir)\n'
                                  'print(f"{len(opened.specs)} runs of the {opened.study.name} study in {results_dir}")'),
    ]
    (tmp_path / "notebooks").mkdir()
    nbformat.write(notebook, tmp_path / "notebooks" / "toy.ipynb")
    toy = CH.Chapter("toy", (PA.PROFILE, PA.RESULTS_DIR),
                     lambda profile: (CH.NotebookJob("toy", "toy", {}, ("paper",)),))
    monkeypatch.setattr(CH, "CHAPTERS", {"toy": toy})
    results = tmp_path / "results" / "smoke"
    assert CH.book_studies("smoke") == ("paper",)
    assert build.execute_notebooks("smoke", results, None, tmp_path, log=lambda _: None) == ["toy"]
    executed = nbformat.read(tmp_path / "book" / "generated" / "toy.ipynb", as_version=4)
    printed = "".join(o.get("text", "") for c in executed.cells for o in c.get("outputs", []))
    from safecl.studies import get_study

    expected = len(get_study("paper").runs("smoke", results))
    assert f"{expected} runs of the paper study in ../results/smoke" in printed
    assert build.execute_notebooks("smoke", results, None, tmp_path, log=lambda _: None) == []
