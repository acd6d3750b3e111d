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
