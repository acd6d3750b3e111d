"""Write the golden progress logs of tests/test_golden.py (tests/golden/*.csv).

    .venv/bin/python scripts/regen_golden.py --list             # the golden runs
    .venv/bin/python scripts/regen_golden.py --force            # all of them, about a minute
    .venv/bin/python scripts/regen_golden.py --force --only halfcheetah-cpo-fast

Each golden run (tests/golden_runs.py: two one-epoch tasks of the smoke profile under a lowered
speed limit) is trained in a temporary folder and its progress log,
without the timing columns, replaces tests/golden/<name>.csv; tests/golden/platform.json records
the packages and CPU features they were written with. Existing files are only replaced with
--force: regenerate when a change of the results is intended (and say so in the commit), never
to make a failing golden test pass. With --only the other files stay, so it refuses to write on
a platform other than the recorded one (the files would come from two machines).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from golden_runs import (  # noqa: E402
    GOLDEN_DIR,
    GOLDEN_RUNS,
    PLATFORM_FILE,
    deterministic_rows,
    platform_fingerprint,
    recorded_platform,
    to_csv_text,
    train_golden,
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", action="append", metavar="NAME",
                        help="regenerate this golden run only (repeatable; see --list)")
    parser.add_argument("--force", action="store_true", help="replace existing golden files")
    parser.add_argument("--list", action="store_true", help="list the golden runs and exit")
    args = parser.parse_args(argv)
    if args.list:
        for run in GOLDEN_RUNS:
            print(run.name, "(exists)" if run.file.exists() else "(missing)")
        return 0
    by_name = {run.name: run for run in GOLDEN_RUNS}
    unknown = sorted(set(args.only or ()) - set(by_name))
    if unknown:
        parser.error(f"unknown golden run(s) {unknown}; see --list")
    runs = [by_name[n] for n in args.only] if args.only else list(GOLDEN_RUNS)
    existing = [run.file for run in runs if run.file.exists()]
    if existing and not args.force:
        print(f"refusing to overwrite {len(existing)} golden file(s) (e.g. "
              f"{existing[0].relative_to(ROOT)}) without --force", file=sys.stderr)
        return 2
    here, recorded = platform_fingerprint(), recorded_platform()
    if args.only and recorded is not None and recorded != here:
        print("refusing --only: the other golden files were written on another platform "
              f"({PLATFORM_FILE.relative_to(ROOT)}); regenerate all of them", file=sys.stderr)
        return 2

    GOLDEN_DIR.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="safecl-golden-") as tmp:
        for run in runs:
            progress = train_golden(run, Path(tmp) / run.name)
            run.file.write_text(to_csv_text(deterministic_rows(progress)))
            print(f"wrote {run.file.relative_to(ROOT)}", flush=True)
    PLATFORM_FILE.write_text(json.dumps(here, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
