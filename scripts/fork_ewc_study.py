"""Move the paper study's EWC runs to the authors' live anchors, keeping every epoch that carries over.

Until ``ewc_anchor`` existed the study's PPO+EWC and Safe EWC runs used frozen anchors (the
penalty of the paper's equation). The paper profile now uses live ones (the authors' code). This
script, run once from the repository root:

- moves every frozen EWC run of ``results/paper/study`` to ``results/ablations/ewc_anchor-frozen/
  paper/study`` (the same grid layout and folder names: ``frozen`` is left out of the config hash);
- forks each such run whose checkpoint is still in its first task visit (epoch <= 50), or whose
  epoch-50 checkpoint is in the commit ``--history`` (the validation runs' commit), into the live
  run's folder of ``results/paper/study`` (:func:`safecl.grid.fork.fork_run`: those epochs
  are the same for both anchors); a moved frozen run still at epoch 50 is then dropped, its fork
  holding the same epochs.

Prints what it did. Nothing is overwritten: a live folder that exists is left as it is.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from safecl.algorithms import uses_ewc  # noqa: E402
from safecl.grid.fork import fork_run  # noqa: E402
from safecl.grid.specs import study_specs  # noqa: E402
from safecl.runfolder import read_checkpoint, read_run_config  # noqa: E402

STUDY = Path("results/paper/study")
FROZEN = Path("results/ablations/ewc_anchor-frozen/paper/study")


def mark_frozen(folder: Path) -> None:
    """Write ``ewc_anchor: frozen`` into a config.json from before the field (hash unchanged)."""
    path = folder / "config.json"
    doc = json.loads(path.read_text())
    if "ewc_anchor" not in doc:
        doc = {**{k: v for k, v in doc.items() if k != "ant_version"}, "ewc_anchor": "frozen",
               "ant_version": doc["ant_version"]}
        path.write_text(json.dumps(doc, indent=2))


def from_history(commit: str, folder: Path, into: Path) -> Path | None:
    """``folder`` as the commit holds it, extracted under ``into``; None if it holds none."""
    listing = subprocess.run(["git", "ls-tree", "--name-only", commit, str(folder) + "/"],
                             capture_output=True, text=True, check=True).stdout
    if not listing.strip():
        return None
    archive = subprocess.run(["git", "archive", commit, str(folder)], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive.stdout, check=True)
    mark_frozen(into / folder)
    return into / folder


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--history", default="a80e747",
                        help="a commit holding the epoch-50 checkpoints of the validation runs")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for run in sorted(STUDY.glob("*/*/seed*")):
            frozen_cfg = read_run_config(run)
            if not uses_ewc(frozen_cfg.algo) or frozen_cfg.ewc_anchor != "frozen":
                continue
            spec = study_specs("paper", [frozen_cfg.robot], [frozen_cfg.algo], [frozen_cfg.seed])[0]
            live_cfg, live = spec.config, spec.folder(STUDY.parent)
            epoch = read_checkpoint(run / "checkpoints" / "last.pt").epoch
            source = run if epoch <= frozen_cfg.epochs_per_task else from_history(args.history, run, Path(tmp))
            if source is not None and not live.exists():
                fork_run(source, live, live_cfg)
                print(f"forked {source} (epoch {read_checkpoint(source / 'checkpoints' / 'last.pt').epoch}) -> {live}")
            if epoch <= frozen_cfg.epochs_per_task and live.exists():
                shutil.rmtree(run)
                print(f"removed {run} (epoch {epoch}: its fork {live} holds the same epochs)")
            else:
                moved = FROZEN / run.relative_to(STUDY)
                moved.parent.mkdir(parents=True, exist_ok=True)
                run.rename(moved)
                print(f"moved {run} (epoch {epoch}) -> {moved}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
