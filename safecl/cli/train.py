"""``safecl train``: one run, resumable, stopped cleanly by SIGINT or SIGTERM after a checkpoint."""

from __future__ import annotations

import argparse
import signal
import sys

from safecl.cli.common import UsageError


def add_train(sub: argparse._SubParsersAction) -> None:
    from safecl.algorithms import ALGORITHMS
    from safecl.config import PROFILES
    from safecl.study import robot_names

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
    p.add_argument("--robot", default="halfcheetah", help=f"one of {', '.join(robot_names())}")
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
    from safecl.runfolder import RunFolder, is_run_skeleton
    from safecl.training.train import train

    overrides = dict(parse_override(text) for text in args.overrides)
    cfg = profile_config(args.profile, robot=args.robot, algo=args.algo, seed=args.seed, **overrides)
    if args.stop_after_epochs is not None and args.stop_after_epochs < 1:
        raise UsageError("--stop-after-epochs must be at least 1")
    if not args.out.strip():
        raise UsageError("--out is empty; give the run folder a name")
    if args.resume and args.overwrite:
        raise UsageError("--resume and --overwrite contradict each other; choose one")
    out = Path(args.out)
    if args.resume and not RunFolder(out).config_path.exists() and not is_run_skeleton(out):
        what = "does not exist" if not out.exists() else "holds no run (no config.json)"
        raise UsageError(f"--resume: {out} {what}, so there is nothing to resume; drop --resume to "
                         "start a new run there")
    with _StopOnSignal() as stop:
        result = train(cfg, out, resume=args.resume, overwrite=args.overwrite,
                       progress_bar=not args.no_progress, stop_after_epochs=args.stop_after_epochs,
                       should_stop=stop)
    state = "finished" if result.finished else "stopped"
    print(f"{state} after {result.epochs}/{cfg.total_epochs} epochs: {RunFolder(result.run_dir).progress_path}")
    if stop.signum is not None and not result.finished:
        print(f"safecl train: stopped by {signal.Signals(stop.signum).name}; the checkpoint is saved, "
              "--resume continues", file=sys.stderr)
        return 128 + stop.signum
    return None
