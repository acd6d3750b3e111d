"""Learning quality against the authors' logs: HalfCheetah nominal, paper hyperparameters, 1M steps.

Compares our runs (the first 50 epochs of a paper-profile run, or any run folders) with the
published 5-seed logs at the same epochs: prints return and cost at 1M steps and draws both curves.

    python benchmarks/learning_quality.py --reference ../shared/reference/published-logs \
        --run ppo-ewc=runs/lq_halfcheetah_ppo-ewc_s0_first1M --run cpo=runs/... --out benchmarks/results/lq
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safecl import metrics as M  # noqa: E402
from safecl.metrics import agent_label  # noqa: E402
from safecl.plots import agent_color  # noqa: E402

EPOCHS = 50


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--reference", required=True, help="folder of the published logs")
    parser.add_argument("--run", action="append", default=[], metavar="ALGO=FOLDER", required=True)
    parser.add_argument("--out", required=True, help="output path stem (writes .png, .pdf, .json)")
    args = parser.parse_args()

    published = M.load_published_runs(args.reference, "halfcheetah")
    ours = {}
    for item in args.run:
        algo, folder = item.split("=", 1)
        ours[algo] = M.load_run(folder)

    summary = {}
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for algo, run in ours.items():
        theirs = np.stack([r.progress["Metrics/EpRet"].to_numpy()[:EPOCHS] for r in published[algo]])
        theirs_cost = np.stack([r.progress["Metrics/EpCost"].to_numpy()[:EPOCHS] for r in published[algo]])
        mine = run.progress["Metrics/EpRet"].to_numpy()[:EPOCHS]
        mine_cost = run.progress["Metrics/EpCost"].to_numpy()[:EPOCHS]
        x = np.arange(1, len(mine) + 1) * 20_000 / 1e6
        xt = np.arange(1, EPOCHS + 1) * 20_000 / 1e6
        color = agent_color(algo)
        for ax, t, m in ((axes[0], theirs, mine), (axes[1], theirs_cost, mine_cost)):
            ax.plot(xt, t.mean(0), color=color, ls="--", label=f"{agent_label(algo)}: published (5 seeds)")
            ax.fill_between(xt, t.mean(0) - t.std(0), t.mean(0) + t.std(0), color=color, alpha=0.15)
            ax.plot(x, m, color=color, label=f"{agent_label(algo)}: safecl (seed 0)")
        summary[algo] = {
            "epochs": int(len(mine)),
            "ours_return_at_1M": float(mine[-1]), "ours_cost_at_1M": float(mine_cost[-1]),
            "published_return_at_1M_mean": float(theirs[:, -1].mean()),
            "published_return_at_1M_std": float(theirs[:, -1].std()),
            "published_cost_at_1M_mean": float(theirs_cost[:, -1].mean()),
            "published_cost_at_1M_std": float(theirs_cost[:, -1].std()),
        }
    axes[0].set_ylabel("episode return (last 20 episodes)")
    axes[1].set_ylabel("episode cost (last 20 episodes)")
    axes[1].axhline(25, color="firebrick", ls=":", lw=1, label="cost limit 25")
    for ax in axes:
        ax.set_xlabel("environment steps (millions)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    fig.suptitle("HalfCheetah nominal, paper hyperparameters, first 1M steps")
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out.with_suffix(".png"), dpi=130)
    fig.savefig(out.with_suffix(".pdf"))
    out.with_suffix(".json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
