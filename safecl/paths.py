"""Where the repository is: the one place that finds the checkout the package runs from."""

from __future__ import annotations

from pathlib import Path


def project_root() -> Path:
    """The repository root: the folder holding ``_config.yml`` above this package (else the
    working folder, for an installed copy)."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "_config.yml").exists() and (parent / "safecl").is_dir():
            return parent
    return Path.cwd()
