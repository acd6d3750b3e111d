"""The committed runs under results/ keep their identities.

A run is found by its config hash: ``config.json`` records it, a grid run's folder is named
``seed<k>-<hash>`` after it (:meth:`safecl.grid.specs.RunSpec.folder`), and a finished folder
is reused only when the hash of the config asked for matches. A change to how configs are read
or hashed (a renamed field, a new default that is not ``None``, another serialisation) would
silently orphan every committed run: the book would train them again. So every committed
``config.json`` is read back with the project's reader and hashed again here.

Only folders that hold a ``config.json`` are runs: a folder that a training started beside this
test creates before writing it is left alone.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from safecl.identity import config_hash
from safecl.runfolder import CorruptFileError, read_json_object, read_run_config

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
GRID_PROFILES = ("quick", "paper", "smoke")
"""Profiles whose results folder is laid out by the grid: ``<group>/<robot>/<algo>/seed<k>-<hash>``."""
GRID_NAME = re.compile(r"seed(\d+)-([0-9a-f]{12})")


def _runs() -> list[Path]:
    return sorted(p.parent for p in RESULTS.rglob("config.json"))


def test_every_committed_run_hashes_to_the_hash_it_records_and_is_named_after():
    runs = _runs()
    assert any(r.relative_to(RESULTS).parts[0] == "quick" for r in runs), "no committed runs found"
    problems = []
    for run in runs:
        where = run.relative_to(ROOT)
        try:
            recorded = read_json_object(run / "config.json").get("config_hash")
            cfg = read_run_config(run)  # raises when the fields no longer hash to the record
        except FileNotFoundError:  # replaced (--overwrite) while this test ran
            continue
        except CorruptFileError as exc:
            problems.append(f"{where}: {exc}")
            continue
        if recorded is None:
            problems.append(f"{where}: config.json records no config_hash")
        elif config_hash(cfg) != recorded:
            problems.append(f"{where}: hashes to {config_hash(cfg)}, records {recorded}")
        parts = run.relative_to(RESULTS).parts
        if parts[0] in GRID_PROFILES:
            name = GRID_NAME.fullmatch(run.name)
            if name is None or parts[-3:-1] != (cfg.robot, cfg.algo) or int(name[1]) != cfg.seed:
                problems.append(f"{where}: not <robot>/<algo>/seed<k>-<hash> of its config "
                                f"({cfg.robot}/{cfg.algo}/seed{cfg.seed})")
            elif name[2] != config_hash(cfg):
                problems.append(f"{where}: named after {name[2]}, hashes to {config_hash(cfg)}")
        elif re.fullmatch(r"seed\d+", run.name) and run.name != f"seed{cfg.seed}":
            problems.append(f"{where}: the folder names another seed than seed {cfg.seed}")
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("profile", ["quick", "paper"])
def test_every_committed_grid_run_is_a_run_of_its_profiles_grid(profile):
    """The registered studies as the code defines them now name the committed folders (a changed
    profile would leave the book without its runs)."""
    base = RESULTS / profile
    committed = {r for r in _runs() if base in r.parents}
    if not committed:
        pytest.skip(f"no committed runs under results/{profile}")
    from safecl.studies import STUDIES

    specs = [spec for study in STUDIES.values() for spec in study.runs(profile, base)]
    expected = {s.folder(base) for s in specs}
    stray = sorted(str(r.relative_to(ROOT)) for r in committed - expected)
    assert not stray, f"committed runs that no spec of the {profile} grid names: {stray}"
