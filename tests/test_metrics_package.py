"""Tests of the layout of safecl.metrics: one module per concern, every name reachable from the
package, and the numbers behind the figures (curves over seeds, run discovery) without drawing."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from safecl import metrics as M

PACKAGE = Path(M.__file__).parent
MODULES = sorted(p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__")


def test_every_exported_name_is_reachable_from_the_package():
    missing = [name for name in M.__all__ if not hasattr(M, name)]
    assert not missing


@pytest.mark.parametrize("module", MODULES)
def test_each_module_says_what_it_holds(module):
    mod = importlib.import_module(f"safecl.metrics.{module}")
    assert mod.__doc__ and len(mod.__doc__.strip()) > 40


@pytest.mark.parametrize("module", MODULES)
def test_no_module_imports_another_modules_private_names(module):
    tree = ast.parse((PACKAGE / f"{module}.py").read_text())
    private = [f"{node.module}.{a.name}" for node in ast.walk(tree)
               if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("safecl")
               for a in node.names if a.name.startswith("_")]
    assert not private


def test_the_metrics_do_not_import_matplotlib():
    # the computations behind the figures moved here so that they need no plotting library
    code = "import sys, safecl.metrics; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _run(values, name="r", steps=None) -> M.Run:
    n = len(values)
    df = pd.DataFrame({M.RETURN: values, M.COST: np.zeros(n),
                       M.TOTAL_STEPS: steps if steps is not None else np.arange(1, n + 1) * 10.0})
    return M.Run(progress=M.check_progress(df), name=name)


def test_stack_runs_aligns_seeds_epoch_by_epoch_and_cuts_to_the_shortest():
    x, Y = M.stack_runs([_run([1.0, 2.0, 3.0]), _run([3.0, 4.0])], M.RETURN)
    assert x.tolist() == [10.0, 20.0]
    assert Y.tolist() == [[1.0, 2.0], [3.0, 4.0]]
    with pytest.raises(ValueError, match="no column"):
        M.stack_runs([_run([1.0])], "Train/KL")


def test_smoothed_is_a_centred_moving_average_and_one_leaves_the_rows_alone():
    Y = np.array([[0.0, 3.0, 6.0]])
    assert M.smoothed(Y, 1) is Y
    assert M.smoothed(Y, 3).tolist() == [[1.5, 3.0, 4.5]]


def test_run_steps_falls_back_to_epochs_times_steps_per_epoch():
    run = _run([1.0, 2.0])
    run.progress = run.progress.drop(columns=[M.TOTAL_STEPS])
    run.config = {"steps_per_epoch": 500}
    assert M.run_steps(run).tolist() == [500.0, 1000.0]


def test_find_runs_expands_folders_and_group_by_agent_keeps_one_robot(tmp_path):
    for name, algo in (("a", "PPO+EWC"), ("b", "ppo_ewc"), ("c", "cpo")):
        folder = tmp_path / "study" / name
        folder.mkdir(parents=True)
        (folder / "progress.csv").write_text(f"{M.RETURN},{M.COST}\n1,0\n")
        (folder / "config.json").write_text(f'{{"algo": "{algo}", "robot": "ant"}}')
    found = M.find_runs([tmp_path / "study"])
    assert [p.name for p in found] == ["a", "b", "c"]
    groups = M.group_by_agent([M.load_run(p) for p in found])
    assert {k: len(v) for k, v in groups.items()} == {"ppo-ewc": 2, "cpo": 1}
    with pytest.raises(FileNotFoundError):
        M.find_runs([tmp_path / "nowhere"])
