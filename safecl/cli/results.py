"""``safecl metrics``, ``safecl plot`` and ``safecl compare``: the paper's metrics, curves and
statistical comparisons from run folders or log files.

The three read runs alike (:func:`selected_runs`, over :func:`safecl.metrics.select_runs`): the
runs that match every ``--where FIELD=VALUE``, less the unfinished ones (each named on stderr),
grouped by agent variant: the algorithm and the config fields in which its runs differ, so the
authors' EWC and the working EWC are two agents, never one.
"""

from __future__ import annotations

import argparse
import sys

from safecl.cli.common import UsageError

VARIANTS_NOTE = (
    "Runs are grouped by agent: the algorithm and every config field in which its runs differ "
    "(not the seed, nor speed or logging fields), named as the book names them, e.g. 'PPO+EWC, "
    "working EWC, lambda 5' and 'PPO+EWC, authors' EWC' (ewc_anchor frozen and live). Unfinished "
    "runs (fewer epochs than their config's) are left out, each named on stderr."
)


def add_where(p: argparse.ArgumentParser) -> None:
    """The ``--where FIELD=VALUE`` option of the three readers."""
    p.add_argument(
        "--where", action="append", default=[], metavar="FIELD=VALUE",
        help="keep only the runs whose config.json has FIELD = VALUE, read as --set reads it "
        "(repeatable; e.g. --where ewc_anchor=frozen). Runs that do not use FIELD (ewc_anchor: "
        "CPO, PPO) are kept; runs without a config.json are not",
    )


def selected_runs(args: argparse.Namespace, paths, shaped_cost_weight: float = 0.0):
    """The runs under ``paths`` that the command reads (:func:`safecl.metrics.select_runs` with
    the ``--where`` filters), the unfinished ones named on stderr, one line each; a usage error
    when none is left."""
    from safecl import metrics as M

    where = [M.parse_where(text) for text in args.where]
    runs = [M.load_run(p, shaped_cost_weight=shaped_cost_weight) for p in M.find_runs(paths)]
    selection = M.select_runs(runs, where)
    for run, why in selection.left_out:
        print(f"safecl {args.command}: left out {run.path}: unfinished ({why})", file=sys.stderr)
    if not selection.groups:
        dropped = [f"{selection.unmatched} do not match --where {' '.join(args.where)}"] * bool(selection.unmatched)
        dropped += [f"{len(selection.left_out)} are unfinished"] * bool(selection.left_out)
        raise UsageError(f"no run left to read: of the {len(runs)} run(s) given, {' and '.join(dropped)}")
    return selection


def add_metrics(sub: argparse._SubParsersAction) -> None:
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
            "safe_ewc_cheetah{0..4}.csv --convention paper --shaped-cost-weight 5. "
            + VARIANTS_NOTE + " The runs must be of one agent: a mix is refused, naming the "
            "fields that differ; pick one with --where (safecl metrics results/paper/study/"
            "halfcheetah/ppo-ewc --where ewc_anchor=frozen)."
        ),
    )
    p.add_argument(
        "paths", nargs="+", metavar="PATH",
        help="progress.csv files or run folders (with config.json), one per seed, or folders "
        "holding run folders",
    )
    add_where(p)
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
        '{task: {metric: {"mean", "std", "n", "ci_low", "ci_high"}}}',
    )
    p.add_argument(
        "--confidence", type=float, default=0.95, metavar="C",
        help="level of the percentile bootstrap interval of the mean over seeds (default 0.95)",
    )
    p.add_argument("--no-ci", action="store_true", help="tables without the confidence intervals")
    p.add_argument(
        "--ddof", type=int, default=0, choices=(0, 1),
        help="delta degrees of freedom of the std over seeds (default 0, as the paper)",
    )
    p.add_argument("--agent", default=None, help="agent name for the table row (default: from the logs)")
    p.set_defaults(func=_run_metrics)


def _run_metrics(args: argparse.Namespace) -> None:
    import json

    from safecl import columns as C
    from safecl import metrics as M
    from safecl.study import PAPER_EPOCHS_PER_TASK, PAPER_SEQUENCE

    if args.epochs_per_task is not None and args.epochs_per_task < 1:
        raise UsageError(f"--epochs-per-task must be positive, got {args.epochs_per_task}")
    selection = selected_runs(args, args.paths, shaped_cost_weight=args.shaped_cost_weight)
    runs = selection.runs
    _check_one_agent(selection)
    for run in runs:
        warning = M.gaps_warning(run)
        if warning:
            print(f"safecl metrics: warning: {warning}", file=sys.stderr)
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
    if sequence is None and not any(C.TASK_INDEX in r.progress.columns for r in runs):
        sequence = PAPER_SEQUENCE
    if epochs is None and not any(C.TASK_INDEX in r.progress.columns for r in runs):
        epochs = PAPER_EPOCHS_PER_TASK
    per_seed = [M.task_metrics(r, sequence, epochs, args.convention) for r in runs]
    if not 0 < args.confidence < 1:
        raise UsageError(f"--confidence must be in (0, 1), got {args.confidence}")
    agg = M.aggregate(per_seed, ddof=args.ddof, confidence=args.confidence)
    if args.format == "json":
        print(json.dumps(M.to_json_summary(agg), indent=2))
        return
    agent = args.agent or next((r.agent for r in runs if r.agent), None) or "agent"
    variant = next((v for v in selection.variants.values() if v.algo == M.agent_key(agent)), None)
    name = variant.label if variant and not args.agent else M.agent_label(agent)  # "..., working EWC"
    robot = next((r.robot for r in runs if r.robot), None)
    frame = M.tidy({agent: agg}, robot=robot)
    caption = (
        f"{name}"
        + (f" on {M.ROBOT_LABELS.get(robot, robot)}" if robot else "")
        + f": mean ± std (ddof={args.ddof})"
        + ("" if args.no_ci else f" [{args.confidence:.0%} bootstrap CI of the mean]")
        + f" over {len(runs)} seed(s), convention {args.convention}"
    )
    # The command shows an interval from one seed on (degenerate with one), as its JSON does.
    table = M.metrics_table(frame, metrics=M.METRICS, bold_best=False, caption=caption,
                            show_ci=not args.no_ci, min_seeds=1)
    print(table.to(args.format), end="")


def _check_one_agent(selection) -> None:
    """Refuse to pool what is not seeds of one agent on one robot, or a run given twice. Runs
    whose agent is unknown (no config.json, a file name that names none) are taken to be the
    caller's seeds of one agent, as they were given."""
    from safecl import metrics as M

    runs = selection.runs  # of one robot (select_runs)
    agents = {r.agent for r in runs if r.agent}
    if len(agents) > 1:
        raise UsageError(f"the runs are of different agents ({', '.join(sorted(agents))}); "
                         "give the seeds of one agent on one robot per call")
    known = {key: v for key, v in selection.variants.items()
             if any(r.agent for r in selection.groups[key])}
    if len(known) > 1:
        mix = M.Selection({k: selection.groups[k] for k in known}, known)
        shown = "; ".join(f"{v.label}: {len(selection.groups[k])} run(s)" for k, v in known.items())
        last = next(reversed(known.values())).settings
        example = f" (e.g. --where {M.setting_text(*last[0])})" if last else ""
        algo = M.agent_label(next(iter(known.values())).algo)  # one algorithm: checked above
        raise UsageError(f"the runs are different variants of {algo} ({shown}), which differ "
                         f"in {M.describe_mix(mix) or 'whether they have a config.json'}; give "
                         "the seeds of one variant per call, "
                         f"picked with --where{example}")
    seen: dict = {}
    for run in runs:
        keys = [("log", run.identity)] + ([("config", run.config["config_hash"])]
                                          if run.config.get("config_hash") else [])
        for key in keys:
            if key in seen:
                raise UsageError(f"the same run is given twice ({seen[key]} and {run.path}); each "
                                 "PATH must be a different seed")
            seen[key] = run.path
    seeds: dict = {}
    for run in runs:
        if run.config and run.seed is not None:
            if run.seed in seeds:
                raise UsageError(f"two runs have seed {run.seed} ({seeds[run.seed]} and {run.path}); "
                                 "each PATH must be a different seed")
            seeds[run.seed] = run.path


def add_plot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot",
        help="learning curves of runs, grouped by agent, into a PNG, SVG or PDF",
        description=(
            "Plot a per-epoch quantity of the runs over environment steps: the task stretches "
            "shaded and named, the runs of one agent as their mean with a +-1 std band, one "
            "colour per agent. RUN is a run folder, a progress.csv, or a folder holding run "
            "folders (e.g. results/quick/study/halfcheetah). One robot per figure. "
            + VARIANTS_NOTE + " An algorithm's variants share its colour and differ in line style (the authors' EWC dashed) or marker (lambda)."
        ),
        epilog="Example: safecl plot results/quick/study/halfcheetah --out cheetah_cost.svg --metric cost",
    )
    p.add_argument("runs", nargs="+", metavar="RUN", help="run folders or folders of runs")
    p.add_argument("--out", required=True, metavar="FILE", help="output figure: .png, .svg or .pdf")
    p.add_argument("--metric", default="return", metavar="NAME",
                   help="return (default), cost, length, or any column of progress.csv, "
                   "e.g. Eval/nominal/EpRet")
    p.add_argument("--smooth", type=int, default=1, metavar="K",
                   help="centred moving average over K epochs (default 1: none)")
    p.add_argument("--log-y", action="store_true", help="symmetric log scale on the y axis")
    p.add_argument("--title", default=None, help="figure title (default: robot and number of runs)")
    add_where(p)
    p.set_defaults(func=_run_plot)


def _run_plot(args: argparse.Namespace) -> None:
    from safecl.reporting.plots import figure_path, plot_runs

    if args.smooth < 1:
        raise UsageError(f"--smooth must be at least 1, got {args.smooth}")
    figure_path(args.out)  # a wrong suffix fails before any run is read
    path = plot_runs(selected_runs(args, args.runs), args.out, args.metric, smooth=args.smooth,
                     title=args.title, log_y=args.log_y)
    print(f"wrote {path}")


def add_compare(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="compare agents: IQM, mean, median with stratified bootstrap CIs, P(improvement)",
        description=(
            "Compare agents over their runs with the aggregate statistics of Agarwal et al. "
            "(2021, rliable): per run and task one score (a per-task metric of safecl metrics), "
            "then per agent the interquartile mean, mean and median over all run-task scores "
            "with stratified bootstrap confidence intervals, and for each pair of agents the "
            "probability that a run of one does better than a run of the other on a task. "
            "RUN is a run folder or a folder holding run folders. One robot at a time. "
            + VARIANTS_NOTE
        ),
        epilog="Example: safecl compare results/quick/study/halfcheetah --metric total_cost --json cmp.json",
    )
    p.add_argument("runs", nargs="+", metavar="RUN", help="run folders or folders of runs")
    p.add_argument("--metric", default="final_reward", metavar="NAME",
                   help="per-task metric: final_reward (default), total_cost, forget_pct, "
                   "cost_forget, forward_transfer, backward_transfer")
    p.add_argument("--convention", choices=("paper", "clean", "clean-train"), default="clean",
                   help="row convention of the metrics (default clean; see safecl metrics --help)")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap resamples (default 2000)")
    p.add_argument("--confidence", type=float, default=0.95, help="interval level (default 0.95)")
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default 0)")
    p.add_argument("--format", choices=("table", "json"), default="table", help="output (default table)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON")
    add_where(p)
    p.set_defaults(func=_run_compare)


def _run_compare(args: argparse.Namespace) -> None:
    import json

    from safecl import metrics as M
    from safecl.reporting.stats import compare, run_scores

    if args.reps < 100:
        raise UsageError(f"--reps must be at least 100, got {args.reps}")
    if not 0 < args.confidence < 1:
        raise UsageError(f"--confidence must be in (0, 1), got {args.confidence}")
    if args.metric not in M.METRICS:
        raise UsageError(f"unknown --metric {args.metric!r}; choose from {', '.join(M.METRICS)}")
    selection = selected_runs(args, args.runs)
    scores, tasks = run_scores(selection.groups, args.metric, args.convention)
    result = compare(scores, tasks, args.metric,
                     higher_is_better=M.METRIC_BETTER.get(args.metric, "higher") == "higher",
                     reps=args.reps, confidence=args.confidence, seed=args.seed,
                     labels=selection.labels)
    text = json.dumps(result.to_json(), indent=2)
    print(text if args.format == "json" else result.table(), end="\n" if args.format == "json" else "")
    if args.json:
        from pathlib import Path

        Path(args.json).write_text(text + "\n")
        print(f"wrote {args.json}")
