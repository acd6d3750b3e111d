"""Learning quality against the authors' logs: HalfCheetah nominal, paper hyperparameters, 1M steps.

Compares our runs (the first 50 epochs of paper-profile runs) with the published 5-seed logs at
the same epochs: prints return and cost at 1M steps and writes the figure of both curves.

    python benchmarks/learning_quality.py \
        --run ppo-ewc=results/validation/halfcheetah/ppo-ewc --out benchmarks/results/learning_quality

The published logs are found or fetched as everywhere else (``safecl reference --help``);
``--reference FOLDER`` names a copy.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from safecl import metrics as M
from safecl import reference
from safecl.experiments.report import against_published
from safecl.plots import plot_against_published, save_figure

EPOCHS = 50


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--reference", default=None,
                        help="folder of the published logs (default: found or fetched, see "
                             "`safecl reference --help`)")
    parser.add_argument("--run", action="append", required=True, metavar="ALGO=FOLDER")
    parser.add_argument("--out", required=True, help="output path stem (writes .png, .pdf, .md)")
    args = parser.parse_args()
    try:
        logs = reference.ensure_logs(args.reference, log=print)
    except reference.ReferenceLogsError as exc:
        parser.exit(2, f"learning_quality: error: {exc}\n")
    published = M.load_published_runs(logs, "halfcheetah")
    ours = {algo: M.load_run(folder) for algo, folder in (item.split("=", 1) for item in args.run)}
    table = against_published(ours, published, EPOCHS)
    print(table.round(1).to_string())
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(plot_against_published(ours, published, EPOCHS), out)
    out.with_suffix(".md").write_text(table.round(1).to_markdown() + "\n")


if __name__ == "__main__":
    main()
