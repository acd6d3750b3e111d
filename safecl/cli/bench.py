"""``safecl bench``: training throughput against the physics limit, printed and optionally as JSON."""

from __future__ import annotations

import argparse

from safecl.cli.common import UsageError, comma_list


def add_bench(sub: argparse._SubParsersAction) -> None:
    from safecl.algorithms import ALGORITHM_NAMES
    from safecl.config import COMPUTE_BACKENDS, PROFILES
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
            "safecl.reporting.bench for how the estimate is made."
        ),
        epilog="Example: safecl bench --robot halfcheetah,ant --algo safe-ewc,cpo --epochs 20 "
        "--json benchmarks/results/today.json",
    )
    p.add_argument("--robot", default="halfcheetah,ant", help=f"comma list of {', '.join(ROBOTS)}")
    p.add_argument("--algo", default="safe-ewc", help=f"comma list of {', '.join(ALGORITHM_NAMES)}")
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

    from safecl.reporting.bench import format_table, machine_info, run_bench, write_json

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
    results = run_bench(comma_list(args.robot), comma_list(args.algo), args.epochs, args.compute,
                        processes or None, profile=args.profile, raw_steps=args.raw_steps)
    print(format_table(results))
    if args.json:
        write_json(results, args.json)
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
