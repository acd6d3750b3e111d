"""The ``safecl`` command line: one subcommand per job, each a thin shell over the library.

Every subcommand validates its arguments and exits with a one-line message naming the bad value
or the file (exit status 2) rather than a traceback from deep inside MuJoCo or PyTorch: bad
values, OS errors (read-only folder, full disk), corrupt run files, a busy run folder, a
non-finite loss. ``--debug`` (on every subcommand) shows the traceback as well.

Exit statuses: 0 done; 1 a grid finished with failed or busy runs; 2 an error (one line on
stderr); 130 / 143 ``safecl train`` stopped by SIGINT / SIGTERM after checkpointing (``--resume``
continues), or another command interrupted.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from safecl.reference import add_command as _add_reference
EXIT_ERROR = 2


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
    p.add_argument(
        "--fault-model",
        default="paper",
        help="paper (the authors' edits, default) or clean (the leg is really gone)",
    )
    p.add_argument("--out", required=True, help="output PNG path")
    p.add_argument("--width", type=int, default=480, help="image width in pixels (default 480)")
    p.add_argument("--height", type=int, default=360, help="image height in pixels (default 360)")
    p.set_defaults(func=_run_render)


def _run_render(args: argparse.Namespace) -> None:
    from safecl.envs import check_fault_model, check_task, get_robot, render_task, save_png

    spec = get_robot(args.robot)  # ValueError naming the valid robots, tasks, fault models
    check_fault_model(spec, args.fault_model)
    check_task(spec, args.task, args.fault_model)
    if not str(args.out).lower().endswith(".png"):
        raise UsageError(f"--out must be a .png path, got {args.out!r}")
    image = render_task(
        spec.name, args.task, args.fault_model, width=args.width, height=args.height
    )
    path = save_png(image, args.out)
    print(f"wrote {path} ({image.shape[1]}x{image.shape[0]}, {spec.name} {args.task}, "
          f"{args.fault_model} fault model)")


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

    from safecl import metrics as M
    from safecl.study import PAPER_EPOCHS_PER_TASK, PAPER_SEQUENCE

    if args.epochs_per_task is not None and args.epochs_per_task < 1:
        raise UsageError(f"--epochs-per-task must be positive, got {args.epochs_per_task}")
    runs = [M.load_run(p, shaped_cost_weight=args.shaped_cost_weight) for p in args.paths]
    _check_one_agent(runs)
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
    if sequence is None and not any(M.TASK_INDEX in r.progress.columns for r in runs):
        sequence = PAPER_SEQUENCE
    if epochs is None and not any(M.TASK_INDEX in r.progress.columns for r in runs):
        epochs = PAPER_EPOCHS_PER_TASK
    per_seed = [M.task_metrics(r, sequence, epochs, args.convention) for r in runs]
    if not 0 < args.confidence < 1:
        raise UsageError(f"--confidence must be in (0, 1), got {args.confidence}")
    agg = M.aggregate(per_seed, ddof=args.ddof, confidence=args.confidence)
    if args.format == "json":
        print(json.dumps(M.to_json_summary(agg), indent=2))
        return
    agent = args.agent or next((r.agent for r in runs if r.agent), None) or "agent"
    robot = next((r.robot for r in runs if r.robot), None)
    frame = M.tidy({agent: agg}, robot=robot)
    caption = (
        f"{M.agent_label(agent)}"
        + (f" on {M.ROBOT_LABELS.get(robot, robot)}" if robot else "")
        + f": mean ± std (ddof={args.ddof})"
        + ("" if args.no_ci else f" [{args.confidence:.0%} bootstrap CI of the mean]")
        + f" over {len(runs)} seed(s), convention {args.convention}"
    )
    table = M.metrics_table(frame, metrics=M.METRICS, bold_best=False, caption=caption,
                            show_ci=not args.no_ci)
    print(table.to(args.format), end="")


def _check_one_agent(runs: list) -> None:
    """Refuse to pool what is not seeds of one agent on one robot, or a run given twice."""
    for what, values in (("agents", {r.agent for r in runs if r.agent}),
                         ("robots", {r.robot for r in runs if r.robot})):
        if len(values) > 1:
            raise UsageError(f"the runs are of different {what} ({', '.join(sorted(values))}); "
                             "give the seeds of one agent on one robot per call")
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


# --- safecl train -------------------------------------------------------------------------------


def _add_train(sub: argparse._SubParsersAction) -> None:
    from safecl.config import ALGORITHMS, PROFILES
    from safecl.study import ROBOTS

    p = sub.add_parser(
        "train",
        help="train one agent on one robot through the task sequence",
        description=(
            "Train one run into a run folder (config.json, progress.csv, checkpoints/). "
            "Defaults come from the profile (smoke: seconds; quick: the study at laptop scale; "
            "paper: the paper's 8 x 1M steps); any config field can be overridden with --set."
        ),
        epilog="Example: safecl train --robot halfcheetah --algo safe-ewc --seed 0 "
        "--profile quick --out runs/x --set ewc_lambda=25. "
        "One writer per run folder: --out is locked (flock on OUT/.lock, released when the process "
        "ends, however it ends), so a second train, --resume or --overwrite on it fails at once. "
        "Ctrl-C or SIGTERM checkpoints after the current epoch and exits with 130 / 143; a second "
        "Ctrl-C stops at once (the last checkpoint is kept). Errors are one line, exit status 2; "
        "--debug adds the traceback.",
    )
    p.add_argument("--robot", default="halfcheetah", help=f"one of {', '.join(ROBOTS)}")
    p.add_argument("--algo", default="safe-ewc", help=f"one of {', '.join(ALGORITHMS)}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--profile", default="quick", help=f"one of {', '.join(PROFILES)} (default quick)")
    p.add_argument("--out", required=True, help="run folder to create (or resume); locked while training")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field, e.g. --set tasks=nominal,back --set ewc_lambda=5")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its last checkpoint, after checking it "
                   "(checksum, config hash, epoch against progress.csv and status.json); lost log "
                   "rows and a missing final status are repaired")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run --out holds (only a run: a folder with other files, or the "
                   "working directory, is refused)")
    p.add_argument("--stop-after-epochs", type=int, default=None, metavar="N",
                   help="checkpoint and stop after N epochs of this call (e.g. the first task of "
                   "a paper run: --profile paper --stop-after-epochs 50); --resume continues")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_train)


class _StopOnSignal:
    """SIGINT/SIGTERM handlers for ``safecl train``: the first asks the run to stop at the next
    epoch boundary (after a checkpoint), a second SIGINT stops at once."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict = {}

    def _handle(self, signum, frame) -> None:  # noqa: ARG002
        if self.signum is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        if self.signum is None:
            print(f"safecl train: {signal.Signals(signum).name} received; stopping after this epoch "
                  "(checkpoint first; Ctrl-C again to stop at once)", file=sys.stderr, flush=True)
        self.signum = signum

    def __enter__(self) -> "_StopOnSignal":
        self._previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)

    def __call__(self) -> bool:
        return self.signum is not None


def _run_train(args: argparse.Namespace) -> int | None:
    from pathlib import Path

    from safecl.config import parse_override, profile_config
    from safecl.runfolder import is_run_skeleton
    from safecl.train import train

    overrides = dict(parse_override(text) for text in args.overrides)
    cfg = profile_config(args.profile, robot=args.robot, algo=args.algo, seed=args.seed, **overrides)
    if args.stop_after_epochs is not None and args.stop_after_epochs < 1:
        raise UsageError("--stop-after-epochs must be at least 1")
    if not args.out.strip():
        raise UsageError("--out is empty; give the run folder a name")
    if args.resume and args.overwrite:
        raise UsageError("--resume and --overwrite contradict each other; choose one")
    out = Path(args.out)
    if args.resume and not (out / "config.json").exists() and not is_run_skeleton(out):
        what = "does not exist" if not out.exists() else "holds no run (no config.json)"
        raise UsageError(f"--resume: {out} {what}, so there is nothing to resume; drop --resume to "
                         "start a new run there")
    with _StopOnSignal() as stop:
        result = train(cfg, out, resume=args.resume, overwrite=args.overwrite,
                       progress_bar=not args.no_progress, stop_after_epochs=args.stop_after_epochs,
                       should_stop=stop)
    state = "finished" if result.finished else "stopped"
    print(f"{state} after {result.epochs}/{cfg.total_epochs} epochs: {result.run_dir / 'progress.csv'}")
    if stop.signum is not None and not result.finished:
        print(f"safecl train: stopped by {signal.Signals(stop.signum).name}; the checkpoint is saved, "
              "--resume continues", file=sys.stderr)
        return 128 + stop.signum
    return None


# --- safecl grid --------------------------------------------------------------------------------


def _add_grid(sub: argparse._SubParsersAction) -> None:
    from safecl.config import PROFILES
    from safecl.study import ROBOTS
    from safecl.experiments.backends import BACKENDS
    from safecl.experiments.grid import PAPER_ALGOS, STUDY_ALGOS

    p = sub.add_parser(
        "grid",
        help="run a study grid (robots x algorithms x seeds, plus the lambda study)",
        description=(
            "Run every missing run of a study grid, resume half-done ones, skip finished ones. "
            "Each run lives in RESULTS/<study|lambda>/<robot>/<algo>/seed<k>-<config hash>/; a changed config "
            "gets a new folder. Ctrl-C or SIGTERM stops cleanly: running runs checkpoint, and the "
            "next call carries on. One driver per results folder (RESULTS/.grid.lock); a run that "
            "fails, or whose worker dies, is reported and the others go on (exit status 1); workers "
            "stop when the driver dies."
        ),
        epilog="Example: safecl grid --profile quick --robots halfcheetah --algos cpo,safe-ewc --seeds 0-1",
    )
    p.add_argument("--profile", default="quick", help=f"one of {', '.join(PROFILES)} (default quick)")
    p.add_argument("--robots", default=",".join(ROBOTS), help="comma list (default: all)")
    p.add_argument("--algos", default=None,
                   help=f"comma list (default: the profile's; paper: {','.join(PAPER_ALGOS)}; "
                   f"smoke and quick: {','.join(STUDY_ALGOS)})")
    p.add_argument("--seeds", default=None, help="e.g. 0-4 or 0,2 (default: the profile's)")
    p.add_argument("--lambda-study", choices=("yes", "no", "only"), default="yes",
                   help="also run the EWC lambda study (default yes)")
    p.add_argument("--results", default=None, help="results folder (default results/<profile>)")
    p.add_argument("--backend", default="local", help=f"one of {', '.join(BACKENDS)} (default local)")
    p.add_argument("--address", default=None, help="Ray cluster address (ray backend): auto or HOST:PORT")
    p.add_argument("--max-parallel", type=int, default=None,
                   help="runs at once (default: the cores divided by --processes)")
    p.add_argument("--processes", type=int, default=None,
                   help="processes per run: each run's envs stepped by this many processes and, "
                   "with 2 or more, its critics updated in a second one (default: the layout "
                   "measured fastest for this many cores, see benchmarks/grid_layout.py; speed "
                   "only, a run's results and folder do not depend on it)")
    p.add_argument("--status", action="store_true",
                   help="print the grid's progress (runs finished, epochs done, the estimated "
                   "time left at the rate in the logs) and exit; runs nothing")
    p.add_argument("--report-every", type=float, default=30.0, help="seconds between status tables")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field of every run, e.g. --set steps_per_task=4000 "
                   "(changes the runs' hashes, so they get their own folders)")
    p.add_argument("--sweep", default=None, metavar="KEY=V1,V2,...",
                   help="vary one config field: the grid is run once per value, each value's "
                   "runs in their own folders (by hash), e.g. --sweep cost_limit=10,25 or "
                   "--sweep init=torch-default,orthogonal; a field that is a comma list takes "
                   "its values separated by ';' (--sweep 'hidden_sizes=64,64;32,32'); --set "
                   "applies to every value; robot, algo and seed are the grid's own axes, and "
                   "the fields the lambda study fixes (tasks, ewc_lambda, eval_every) need "
                   "--lambda-study no")
    p.set_defaults(func=_run_grid)


def _run_grid(args: argparse.Namespace) -> None:
    from safecl.config import parse_override
    from safecl.experiments.backends import default_layout, grid_status, run_grid, summarize
    from safecl.experiments.grid import (
        lambda_specs, parse_seeds, parse_sweep, run_order, study_specs, swept,
    )

    seeds = parse_seeds(args.seeds) if args.seeds else None
    overrides = dict(parse_override(text) for text in args.overrides)
    algos = _comma_list(args.algos) if args.algos is not None else None
    for name, value in (("--max-parallel", args.max_parallel), ("--processes", args.processes)):
        if value is not None and value < 1:
            raise UsageError(f"{name} must be at least 1")
    from safecl.config import profile_config

    max_parallel, processes = default_layout(os.cpu_count() or 1, args.max_parallel, args.processes,
                                             profile_config(args.profile).num_envs)
    if "processes" not in overrides:
        overrides["processes"] = processes
    sweep_key, sweep = parse_sweep(args.sweep) if args.sweep else (None, ((None, None),))
    if sweep_key is not None and sweep_key in overrides:
        raise UsageError(f"--sweep {sweep_key} and --set {sweep_key}: give the field one way")
    specs = []
    for text, value in sweep:
        values = overrides if sweep_key is None else {**overrides, sweep_key: value}
        some = []
        if args.lambda_study != "only":
            some += study_specs(args.profile, _comma_list(args.robots), algos, seeds, **values)
        if args.lambda_study != "no":
            fixed = sorted({"robot", "algo", "seed", "tasks", "ewc_lambda", "eval_every"} & set(values))
            if fixed:
                how = "--sweep" if fixed == [sweep_key] else "--set"
                raise UsageError(f"{how} {', '.join(fixed)}: fixed by the lambda study; add --lambda-study no")
            some += lambda_specs(args.profile, **values)
        specs += some if sweep_key is None else swept(some, sweep_key, text)
    specs = run_order(specs)
    results = args.results or f"results/{args.profile}"
    if not results.strip():
        raise UsageError("--results is empty; give the results folder a name")
    if args.status:
        import pandas as pd

        table, summary = grid_status(specs, results, max_parallel)
        with pd.option_context("display.max_rows", None, "display.width", 160):
            print(table.drop(columns=["robot", "algo"]).to_string(index=False, float_format="{:.1f}".format))
        print(summary)
        return
    print(f"{len(specs)} runs of profile {args.profile!r} in {results} ({args.backend} backend, "
          f"{max_parallel} at once, {processes} process{'es' if processes > 1 else ''} each)")
    outcomes = run_grid(specs, results, backend=args.backend, max_parallel=max_parallel,
                        address=args.address, report_every=args.report_every)
    print(summarize(outcomes))
    if any(o.state in ("failed", "busy") for o in outcomes):
        raise SystemExit(1)


def _comma_list(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",")]
    if any(not t for t in items):
        raise UsageError(f"malformed comma list {text!r}")
    return items


# --- safecl bench -------------------------------------------------------------------------------


def _add_bench(sub: argparse._SubParsersAction) -> None:
    from safecl.config import ALGORITHMS, COMPUTE_BACKENDS, PROFILES
    from safecl.study import ROBOTS

    p = sub.add_parser(
        "bench",
        help="measure training throughput against the raw simulator rate",
        description=(
            "In one process run, for each robot and algorithm: the raw simulator rate on the "
            "cores the training uses, then EPOCHS epochs of a real training run (paper "
            "hyperparameters), one EWC Fisher and one evaluation; prints the rollout rate, the "
            "update's seconds per epoch, the Fisher's seconds, the end-to-end rate and its ratio "
            "to the raw rate, an estimate of a whole 8M-step run and the peak memory. See "
            "safecl.bench for how the estimate is made."
        ),
        epilog="Example: safecl bench --robot halfcheetah,ant --algo safe-ewc,cpo --epochs 20 "
        "--json benchmarks/results/today.json",
    )
    p.add_argument("--robot", default="halfcheetah,ant", help=f"comma list of {', '.join(ROBOTS)}")
    p.add_argument("--algo", default="safe-ewc", help=f"comma list of {', '.join(ALGORITHMS)}")
    p.add_argument("--epochs", type=int, default=20, help="training epochs per benchmark (default 20)")
    p.add_argument("--compute", choices=COMPUTE_BACKENDS, default="compiled",
                   help="the config's compute_backend: plain (the reference), fast, compiled (default)")
    p.add_argument("--processes", type=int, default=None, metavar="K",
                   help="the config's processes: envs stepped by K processes, this one included, "
                   "and the critics' steps in a second one (default: one per core; 0: None, "
                   "everything in this process)")
    p.add_argument("--profile", default="paper", help=f"one of {', '.join(PROFILES)} (default paper)")
    p.add_argument("--raw-steps", type=int, default=20_000, help="steps per process of the raw rate")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON")
    p.set_defaults(func=_run_bench)


def _run_bench(args: argparse.Namespace) -> None:
    import os

    from safecl.bench import format_table, machine_info, run_bench, write_json

    if args.epochs < 1:
        raise UsageError("--epochs must be at least 1")
    if args.raw_steps < 1:
        raise UsageError("--raw-steps must be at least 1")
    processes = args.processes
    if processes is None:
        processes = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    if processes < 0:
        raise UsageError("--processes must be >= 0")
    if args.json:
        _check_writable(args.json)  # fail now, not after the whole benchmark
    info = machine_info()
    print(f"safecl bench: {info['cpu']}, {info['cores']} cores, torch {info['torch']}, "
          f"mujoco {info['mujoco']}; compute {args.compute}, "
          f"processes {processes or None}, {args.epochs} epochs, profile {args.profile}")
    results = run_bench(_comma_list(args.robot), _comma_list(args.algo), args.epochs, args.compute,
                        processes or None, profile=args.profile, raw_steps=args.raw_steps)
    print(format_table(results))
    if args.json:
        write_json(results, args.json)
        print(f"wrote {args.json}")


# --- safecl eval --------------------------------------------------------------------------------


def _add_eval(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "eval",
        help="evaluate a trained run's policy per task (return, cost, length; optional video)",
        description=(
            "Load a policy snapshot of RUN (a run folder) and run it for N episodes on each task "
            "in fresh environments; print return, cost (steps above the speed limit) and episode "
            "length per task: mean, std and a bootstrap 95% confidence interval of the mean. "
            "Snapshots: 'last' and one per task visit, e.g. visit3-front (see safecl.policy)."
        ),
        epilog="Example: safecl eval runs/x --checkpoint visit1-back --tasks nominal,back "
        "--episodes 10 --json eval.json --video x.mp4",
    )
    p.add_argument("run", metavar="RUN", help="run folder (with policies/)")
    p.add_argument("--checkpoint", default="last", metavar="NAME",
                   help="policy snapshot: last (default), visit<k>-<task> or a .pt path; "
                   "--list-checkpoints shows them")
    p.add_argument("--list-checkpoints", action="store_true", help="list the run's snapshots and exit")
    p.add_argument("--tasks", default=None, metavar="T1,T2",
                   help="comma list of tasks (default: nominal and the robot's leg-loss tasks)")
    p.add_argument("--episodes", type=int, default=10, metavar="N", help="episodes per task (default 10)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the episodes (default 0)")
    p.add_argument("--stochastic", action="store_true",
                   help="sample actions from the Gaussian policy (default: its mean)")
    p.add_argument("--max-episode-steps", type=int, default=None, metavar="T",
                   help="episode time limit (default: the run's)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON")
    p.add_argument("--video", default=None, metavar="FILE",
                   help="write one episode per task as a captioned video: .mp4 or .gif")
    p.add_argument("--size", default="480x360", metavar="WxH", help="video frame size (default 480x360)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_eval)


def _run_eval(args: argparse.Namespace) -> None:
    from safecl.evaluate import evaluate_policy
    from safecl.policy import list_policies, load_policy
    from safecl.video import check_video_path

    if args.list_checkpoints:
        names = list_policies(args.run)
        print("\n".join(names) if names else f"{args.run}: no policy snapshots")
        return
    if args.episodes < 1:
        raise UsageError(f"--episodes must be at least 1, got {args.episodes}")
    if args.max_episode_steps is not None and args.max_episode_steps < 1:
        raise UsageError(f"--max-episode-steps must be at least 1, got {args.max_episode_steps}")
    if args.video:
        check_video_path(args.video)
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size must be WIDTHxHEIGHT, e.g. 480x360, got {args.size!r}") from None
    if not (16 <= width <= 4096 and 16 <= height <= 4096) or width % 2 or height % 2:
        raise UsageError(f"--size needs even sides between 16 and 4096, got {args.size!r}")
    tasks = _comma_list(args.tasks) if args.tasks else None
    policy = load_policy(args.run, args.checkpoint)
    result = evaluate_policy(policy, tasks, args.episodes, args.seed,
                             deterministic=not args.stochastic,
                             max_episode_steps=args.max_episode_steps, video=args.video,
                             video_size=(width, height), progress_bar=not args.no_progress)
    info = policy.info
    print(f"{info['robot']} / {info['algo']} / seed {info['seed']}: policy {policy.name!r} "
          f"(epoch {info['epoch']}, {info['total_steps']} steps, trained last on "
          f"{info['task']!r}); {'stochastic' if args.stochastic else 'deterministic'} actions, "
          f"{args.episodes} episode(s) per task, seed {args.seed}")
    print(result.table(), end="")
    if args.json:
        print(f"wrote {result.write_json(args.json)}")
    if args.video:
        print(f"wrote {args.video}")


# --- safecl plot --------------------------------------------------------------------------------


def _add_plot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot",
        help="learning curves of runs, grouped by agent, into a PNG, SVG or PDF",
        description=(
            "Plot a per-epoch quantity of the runs over environment steps: the task stretches "
            "shaded and named, the runs of one agent as their mean with a +-1 std band, one "
            "colour per agent. RUN is a run folder, a progress.csv, or a folder holding run "
            "folders (e.g. results/quick/study/halfcheetah). One robot per figure."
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
    p.set_defaults(func=_run_plot)


def _run_plot(args: argparse.Namespace) -> None:
    from safecl.plots import plot_runs

    if args.smooth < 1:
        raise UsageError(f"--smooth must be at least 1, got {args.smooth}")
    path = plot_runs(args.runs, args.out, args.metric, smooth=args.smooth, title=args.title,
                     log_y=args.log_y)
    print(f"wrote {path}")


# --- safecl compare -----------------------------------------------------------------------------


def _add_compare(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="compare agents: IQM, mean, median with stratified bootstrap CIs, P(improvement)",
        description=(
            "Compare agents over their runs with the aggregate statistics of Agarwal et al. "
            "(2021, rliable): per run and task one score (a per-task metric of safecl metrics), "
            "then per agent the interquartile mean, mean and median over all run-task scores "
            "with stratified bootstrap confidence intervals, and for each pair of agents the "
            "probability that a run of one does better than a run of the other on a task. "
            "RUN is a run folder or a folder holding run folders; runs are grouped by the "
            "agent in their config.json. One robot at a time."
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
    p.set_defaults(func=_run_compare)


def _run_compare(args: argparse.Namespace) -> None:
    import json

    from safecl import metrics as M
    from safecl.stats import compare, run_scores

    if args.reps < 100:
        raise UsageError(f"--reps must be at least 100, got {args.reps}")
    if not 0 < args.confidence < 1:
        raise UsageError(f"--confidence must be in (0, 1), got {args.confidence}")
    if args.metric not in M.METRICS:
        raise UsageError(f"unknown --metric {args.metric!r}; choose from {', '.join(M.METRICS)}")
    groups = M.group_by_agent([M.load_run(p) for p in M.find_runs(args.runs)])
    scores, tasks = run_scores(groups, args.metric, args.convention)
    result = compare(scores, tasks, args.metric,
                     higher_is_better=M.METRIC_BETTER.get(args.metric, "higher") == "higher",
                     reps=args.reps, confidence=args.confidence, seed=args.seed)
    text = json.dumps(result.to_json(), indent=2)
    print(text if args.format == "json" else result.table(), end="\n" if args.format == "json" else "")
    if args.json:
        from pathlib import Path

        Path(args.json).write_text(text + "\n")
        print(f"wrote {args.json}")


def _check_writable(path: str) -> None:
    """Raise the OS error now if ``path`` cannot be written (its folder is created if needed)."""
    from pathlib import Path

    target = Path(path)
    if target.is_dir():
        raise UsageError(f"--json {path} is a folder; give a file name")
    target.parent.mkdir(parents=True, exist_ok=True)
    existed = target.exists()
    with open(target, "a"):
        pass
    if not existed:
        target.unlink()


# --- parser and entry point ---------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="safecl",
        description=(
            "Safe continual RL on MuJoCo robots that lose legs: train agents, compute the "
            "paper's metrics, render the tasks, run study grids; evaluate, watch, plot and "
            "compare trained runs."
        ),
        epilog=(
            "Errors are one line naming the problem and the file (add --debug to a subcommand "
            "for the traceback). Exit statuses: 0 done; 1 a grid with failed or busy runs; 2 an "
            "error; 130 / 143 stopped by SIGINT / SIGTERM (train: after a checkpoint, --resume "
            "continues)."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    _add_train(sub)
    _add_grid(sub)
    _add_render(sub)
    _add_metrics(sub)
    _add_bench(sub)
    _add_reference(sub)
    _add_eval(sub)
    _add_plot(sub)
    _add_compare(sub)
    for command in sub.choices.values():
        command.add_argument("--debug", action="store_true",
                             help="show the traceback of an error, not only its one-line message")
    return parser


def error_line(exc: BaseException) -> str:
    """One line for an expected failure: the message, an OS error's reason and file."""
    from safecl.runfolder import SafeclError, describe_os_error

    if isinstance(exc, OSError) and not isinstance(exc, SafeclError):
        text = describe_os_error(exc)
    else:
        text = str(exc) or type(exc).__name__
    text = " ".join(text.split())
    return text if len(text) <= 500 else text[:497] + "..."


def _expected(exc: BaseException) -> bool:
    """Whether ``exc`` is a failure the user can act on (printed as one line), not a bug."""
    from safecl.runfolder import SafeclError

    return isinstance(exc, (UsageError, ValueError, OSError, FloatingPointError, SafeclError))


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; expected failures become one line on stderr and ``SystemExit(2)``."""
    command, debug = "safecl", False
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command, debug = f"safecl {args.command}", args.debug
        code = args.func(args)
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{command}: interrupted", file=sys.stderr)
        raise SystemExit(130) from None
    except Exception as exc:
        if not _expected(exc):
            raise
        if debug:
            import traceback

            traceback.print_exc()
        print(f"{command}: error: {error_line(exc)}", file=sys.stderr)
        raise SystemExit(EXIT_ERROR) from None
    return code or 0


if __name__ == "__main__":
    sys.exit(main())
