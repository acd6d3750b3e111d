"""The layout of safecl.metrics: one module per concern, every name reachable from the package,
no private imports across modules, no plotting library."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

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
