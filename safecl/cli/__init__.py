"""The ``safecl`` command line: one subcommand per job, each a thin shell over the library.

Every subcommand validates its arguments and exits with a one-line message naming the bad value
or the file (exit status 2) rather than a traceback from deep inside MuJoCo or PyTorch: bad
values, OS errors (read-only folder, full disk), corrupt run files, a busy run folder, a
non-finite loss. ``--debug`` (on every subcommand) shows the traceback as well.

Robots and algorithms added outside the package (``register_robot``, ``register_algorithm``; the
README's "Extending") are known to a command once their modules are imported: name them, a comma
list, in ``$SAFECL_IMPORT`` (``SAFECL_IMPORT=mylab.robots safecl train --robot hopper ...``;
:func:`safecl.config.import_extensions`).

Exit statuses: 0 done; 1 a grid finished with failed or busy runs; 2 an error (one line on
stderr); 130 / 143 ``safecl train`` stopped by SIGINT / SIGTERM after checkpointing (``--resume``
continues), or another command interrupted.

One module per group of subcommands, each adding its parsers (``add_<command>``): :mod:`.train`,
:mod:`.grid`, :mod:`.results` (metrics, plot, compare), :mod:`.bench`, :mod:`.watch` (render,
eval); ``safecl reference`` is :func:`safecl.reference.add_command`. This module builds the
parser and turns expected failures into one line.
"""

from __future__ import annotations

import argparse
import sys

from safecl.cli import bench, grid, results, train, watch
from safecl.cli.common import Parser, UsageError
from safecl.config import import_extensions
from safecl.reference import add_command as add_reference

__all__ = ["EXIT_ERROR", "UsageError", "build_parser", "error_line", "main"]

EXIT_ERROR = 2


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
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
            "continues). Robots and algorithms registered by other modules: name the modules in "
            "$SAFECL_IMPORT (a comma list)."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    train.add_train(sub)
    grid.add_grid(sub)
    watch.add_render(sub)
    results.add_metrics(sub)
    bench.add_bench(sub)
    add_reference(sub)
    watch.add_eval(sub)
    results.add_plot(sub)
    results.add_compare(sub)
    for command in sub.choices.values():
        command.add_argument("--debug", action="store_true",
                             help="show the traceback of an error, not only its one-line message")
    parser.commands = sub.choices  # where a mistyped option's fix is looked for (Parser)
    return parser


MAX_ERROR_LINE = 2500
"""The longest one-line error: every config field's name fits (about 1,500 characters)."""


def error_line(exc: BaseException) -> str:
    """One line for an expected failure: the message, an OS error's reason and file; cut at
    :data:`MAX_ERROR_LINE` characters (room for a list of every config field, not for a dump)."""
    from safecl.runfolder import SafeclError, describe_os_error

    if isinstance(exc, OSError) and not isinstance(exc, SafeclError):
        text = describe_os_error(exc)
    else:
        text = str(exc) or type(exc).__name__
    text = " ".join(text.split())
    return text if len(text) <= MAX_ERROR_LINE else text[:MAX_ERROR_LINE - 3] + "..."


def _expected(exc: BaseException) -> bool:
    """Whether ``exc`` is a failure the user can act on (printed as one line), not a bug."""
    from safecl.runfolder import SafeclError

    return isinstance(exc, (UsageError, ValueError, OSError, FloatingPointError, SafeclError))


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; expected failures become one line on stderr and ``SystemExit(2)``."""
    command, debug = "safecl", False
    try:
        import_extensions()  # $SAFECL_IMPORT's robots and algorithms, in the help texts too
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
