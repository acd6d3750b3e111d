"""The ``safecl`` command line: one subcommand per job, each a thin shell over the library.

Every subcommand validates its arguments and exits with a one-line message naming the bad value
(exit status 2) rather than a traceback from deep inside MuJoCo or PyTorch.
"""

from __future__ import annotations

import argparse
import sys


class UsageError(ValueError):
    """A bad command-line value; printed as ``safecl: error: ...`` with exit status 2."""


# --- safecl render ------------------------------------------------------------------------------


def _add_render(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render",
        help="render a still image of a robot in a task (headless)",
        description="Render a still of ROBOT in TASK to a PNG file, headless (EGL or OSMesa).",
    )
    p.add_argument("--robot", required=True, help="halfcheetah or ant")
    p.add_argument("--task", default="nominal", help="nominal, back or front (default nominal)")
    p.add_argument("--fault-model", default="paper", help="paper (authors' edits) or clean")
    p.add_argument("--out", required=True, help="output PNG path")
    p.add_argument("--width", type=int, default=480)
    p.add_argument("--height", type=int, default=360)
    p.set_defaults(func=_run_render)


def _run_render(args: argparse.Namespace) -> None:
    raise UsageError("render is not implemented yet")


# --- safecl metrics -----------------------------------------------------------------------------


def _add_metrics(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "metrics",
        help="per-task Total Cost, Forget %% and Final Reward over seeds of one agent",
        description=(
            "Compute the paper's per-task metrics (Total Cost, Task Forget Percentage, Final "
            "Task Reward) and the extra ones (cost_forget, forward_transfer, backward_transfer) "
            "from per-epoch progress logs, one PATH per seed of ONE agent, and print their mean "
            "and std over the seeds."
        ),
        epilog=(
            "Conventions: 'paper' indexes rows exactly as the published analysis (reproduces "
            "Tables I and II from the authors' logs); 'clean' aligns final/immediate with the "
            "visit boundaries, skipping epochs whose 20-episode window still holds the previous "
            "task, and uses per-task evaluation columns (Eval/<task>/EpRet) when the log has "
            "them; 'clean-train' is 'clean' without evaluation columns. See "
            "safecl.metrics.task_metrics for the formulas. "
            "Example (the authors' Safe EWC logs, whose return is shaped): safecl metrics "
            "safe_ewc_cheetah{0..4}.csv --convention paper --shaped-cost-weight 5"
        ),
    )
    p.add_argument(
        "paths", nargs="+", metavar="PATH",
        help="progress.csv files or run folders (with config.json), one per seed",
    )
    p.add_argument(
        "--sequence", default=None, metavar="TASKS",
        help="comma-separated task sequence, e.g. nominal,back,nominal (default: the run's "
        "config.json schedule, else the paper's nominal,back,nominal,front,back,nominal,front,nominal)",
    )
    p.add_argument(
        "--epochs-per-task", type=int, default=None, metavar="E",
        help="epochs per task visit (default: steps_per_task / steps_per_epoch from config.json, else 50)",
    )
    p.add_argument(
        "--convention", choices=("paper", "clean", "clean-train"), default="clean",
        help="row convention for final/immediate returns (default: clean)",
    )
    p.add_argument(
        "--shaped-cost-weight", type=float, default=0.0, metavar="W",
        help="add W * Metrics/EpCost back to a shaped Metrics/EpRet (the authors' Safe EWC logs: 5)",
    )
    p.add_argument(
        "--format", choices=("table", "markdown", "html", "latex", "json"), default="table",
        help="output: aligned text (default), Markdown, HTML, LaTeX (booktabs), or JSON "
        '{task: {metric: {"mean", "std", "n"}}}',
    )
    p.add_argument(
        "--ddof", type=int, default=0, choices=(0, 1),
        help="delta degrees of freedom of the std over seeds (default 0, as the paper)",
    )
    p.add_argument("--agent", default=None, help="agent name for the table row (default: from the logs)")
    p.set_defaults(func=_run_metrics)


def _run_metrics(args: argparse.Namespace) -> None:
    import json

    from safecl import metrics as M

    if args.epochs_per_task is not None and args.epochs_per_task < 1:
        raise UsageError(f"--epochs-per-task must be positive, got {args.epochs_per_task}")
    runs = [M.load_run(p, shaped_cost_weight=args.shaped_cost_weight) for p in args.paths]
    sequence = M.parse_sequence(args.sequence) if args.sequence else None
    epochs = args.epochs_per_task
    if sequence is None:
        seqs = {r.sequence for r in runs if r.config and r.sequence}
        if len(seqs) > 1:
            raise UsageError("the runs' config.json files name different task sequences; pass --sequence")
        sequence = seqs.pop() if seqs else None
    if epochs is None:
        eps = {r.epochs_per_task for r in runs if r.config and r.epochs_per_task}
        if len(eps) > 1:
            raise UsageError("the runs' config.json files give different epochs per task; pass --epochs-per-task")
        epochs = eps.pop() if eps else None
    if sequence is None and not any(M.TASK_INDEX in r.progress.columns for r in runs):
        sequence = M.PAPER_SEQUENCE
    if epochs is None and not any(M.TASK_INDEX in r.progress.columns for r in runs):
        epochs = M.PAPER_EPOCHS_PER_TASK
    per_seed = [M.task_metrics(r, sequence, epochs, args.convention) for r in runs]
    agg = M.aggregate(per_seed, ddof=args.ddof)
    if args.format == "json":
        print(json.dumps(M.to_json_summary(agg), indent=2))
        return
    agent = args.agent or next((r.agent for r in runs if r.agent), None) or "agent"
    robot = next((r.robot for r in runs if r.robot), None)
    frame = M.tidy({agent: agg}, robot=robot)
    caption = (
        f"{M.agent_label(agent)}"
        + (f" on {M.ROBOT_LABELS.get(robot, robot)}" if robot else "")
        + f": mean ± std (ddof={args.ddof}) over {len(runs)} seed(s), convention {args.convention}"
    )
    table = M.metrics_table(frame, metrics=M.METRICS, bold_best=False, caption=caption)
    print(table.to(args.format), end="")


# --- parser and entry point ---------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="safecl",
        description=(
            "Safe continual RL on MuJoCo robots that lose legs: train agents, compute the "
            "paper's metrics, render the tasks, run study grids."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    _add_render(sub)
    _add_metrics(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.func(args)
    except (UsageError, ValueError, FileNotFoundError, FileExistsError) as exc:
        parser.exit(2, f"safecl {args.command}: error: {exc}\n")
    except KeyboardInterrupt:
        parser.exit(130, "safecl: interrupted\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
