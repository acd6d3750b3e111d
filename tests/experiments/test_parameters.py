"""Each notebook's parameters cell is its declaration in safecl.experiments.parameters; checks name
the bad parameter; the book passes each notebook what it declares."""

from __future__ import annotations

import ast
from pathlib import Path

import nbformat
import pytest

from safecl.experiments import parameters as P

NOTEBOOKS = Path(__file__).resolve().parents[2] / "notebooks"


def _parameters_cell(name: str) -> list[tuple[str, object]]:
    notebook = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    cells = [c for c in notebook.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(cells) == 1, f"{name}: one parameters cell"
    return [(node.targets[0].id, ast.literal_eval(node.value))
            for node in ast.parse(cells[0].source).body]


def test_every_notebook_is_declared_and_its_cell_assigns_the_declared_defaults_in_order():
    assert sorted(P.NOTEBOOKS) == sorted(p.stem for p in NOTEBOOKS.glob("*.ipynb"))
    for name in P.NOTEBOOKS:
        assert _parameters_cell(name) == list(P.defaults(name).items()), name


def test_every_notebook_checks_its_parameters_first():
    for name in P.NOTEBOOKS:
        source = "".join(c.source for c in nbformat.read(NOTEBOOKS / f"{name}.ipynb", 4).cells)
        assert f'parameters.check("{name}", globals())' in source, name


def test_checks_name_the_bad_parameter():
    good = P.defaults("results") | {"profile": "quick", "robot": "ant", "seeds": [0, 1]}
    P.check("results", good)
    with pytest.raises(ValueError, match="parameter 'profile' must be one of"):
        P.check("results", good | {"profile": "huge"})
    with pytest.raises(ValueError, match="parameter 'robot'"):
        P.check("results", good | {"robot": "hopper"})
    with pytest.raises(TypeError, match="parameter 'max_parallel' must be int, got str '2'"):
        P.check("results", good | {"max_parallel": "2"})
    with pytest.raises(TypeError, match="parameter 'train_missing' must be bool"):
        P.check("results", good | {"train_missing": None})
    with pytest.raises(TypeError, match="parameter 'seed' must be int, got bool"):
        P.check("watch", P.defaults("watch") | {"seed": True})


def test_the_book_passes_each_notebook_only_what_it_declares():
    assert P.takes("results", P.RESULTS_DIR) and P.takes("results", P.REFERENCE_DIR)
    assert not P.takes("validation", P.RESULTS_DIR)  # its results_dir is always the paper study's
    assert P.takes("validation", P.REFERENCE_DIR) and not P.takes("tasks", P.TRAIN_MISSING)
