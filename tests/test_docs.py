"""The project stands on its own: no reference to notes that only its developers had."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# spelled in two pieces so that this file does not match itself
PRIVATE_NOTES = re.compile(r"\b" + "SP" + r"EC\b")


def _tracked_text_files() -> list[Path]:
    try:
        names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                               check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the tracked files are unknown")
    wanted = (".py", ".md", ".ipynb", ".yml", ".toml", ".txt", ".sh", "Makefile")
    return [ROOT / n for n in names if n.endswith(wanted) and (ROOT / n).is_file()]


def test_no_reference_to_the_private_spec_notes():
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in _tracked_text_files()
            for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
            if PRIVATE_NOTES.search(line)]
    assert not hits, f"the study's settings are cited from book/specification.md, not: {hits[:10]}"


def test_every_spec_section_cited_in_the_library_exists():
    chapter = (ROOT / "book" / "specification.md").read_text()
    sections = set(re.findall(r"^## §(\d+) ", chapter, flags=re.M))
    cited = {m for p in (ROOT / "safecl").rglob("*.py")
             for m in re.findall(r"[Ss]pec §(\d+)", p.read_text())}
    assert cited and cited <= sections, f"cited {sorted(cited)}, chapter has {sorted(sections)}"


def test_the_readmes_layout_names_real_paths_and_every_part_of_the_package():
    import re

    readme = (ROOT / "README.md").read_text()
    layout = readme[readme.index("## Layout"):readme.index("\n## ", readme.index("## Layout") + 5)]
    named = set(re.findall(r"`((?:safecl|notebooks|book|tests|benchmarks|scripts|results)/[\w./-]*)`", layout))
    missing = sorted(p for p in named if not (ROOT / p.rstrip("/")).exists())
    assert not missing, f"the README's layout names paths that do not exist: {missing}"
    parts = {f"safecl/{p.name}/" if p.is_dir() else f"safecl/{p.name}"
             for p in (ROOT / "safecl").iterdir()
             if p.name != "__init__.py" and not p.name.startswith((".", "__pycache__"))
             and (p.suffix == ".py" or (p / "__init__.py").exists())}
    unnamed = sorted(parts - named)
    assert not unnamed, f"parts of safecl/ the README's layout does not name: {unnamed}"


def test_every_test_or_notebook_file_a_document_cites_exists():
    import re

    cited = re.compile(r"(?<![\w/])((?:tests|notebooks)/[\w/.-]+\.(?:py|ipynb))")
    stale = []
    for path in _tracked_text_files():
        if "results" in path.relative_to(ROOT).parts[:1]:
            continue
        for name in set(cited.findall(path.read_text(errors="replace"))):
            if not (ROOT / name).exists():
                stale.append(f"{path.relative_to(ROOT)} cites {name}")
    assert not stale, stale
