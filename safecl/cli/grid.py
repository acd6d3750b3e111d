"""``safecl grid``: every run of a study grid, missing ones trained, half-done ones resumed; ``--status``."""

from __future__ import annotations

import argparse
import os

from safecl.cli.common import UsageError, comma_list


def add_grid(sub: argparse._SubParsersAction) -> None:
    from safecl.config import PROFILES
    from safecl.study import ROBOTS
    from safecl.grid.backends import BACKENDS
    from safecl.grid.specs import STUDY_ALGOS
    from safecl.algorithms import PAPER_AGENTS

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
    from safecl.studies import STUDIES

    studies = "; ".join(f"{name}: {', '.join(f'{st.name} ({st.what})' for st in study.stages)}"
                        for name, study in STUDIES.items())
    p.add_argument("--study", choices=tuple(STUDIES), default="paper",
                   help="the registered study to train, stage by stage (a stage that needs a "
                   "study's choice, such as the working-EWC agents' lambda*, is trained once the "
                   "stage before has made it: RESULTS/choices/<study>.json). The studies and "
                   f"their stages: {studies}. Every run lives in the folder of its config, so "
                   "studies that share a run share its folder")
    p.add_argument("--profile", default="quick", help=f"one of {', '.join(PROFILES)} (default quick)")
    p.add_argument("--robots", default=",".join(ROBOTS), help="comma list (default: all)")
    p.add_argument("--algos", default=None,
                   help=f"comma list (default: the profile's; paper: {','.join(PAPER_AGENTS)}; "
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
    p.add_argument("--seeds-per-process", type=int, default=1, metavar="S",
                   help="train up to S runs that differ only in seed in one process, their "
                   "updates batched over seeds (PPO family on the fast backend; other runs one "
                   "per process); a run's results and folder do not depend on it (default 1)")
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
    from safecl.grid.backends import default_layout, grid_status, run_grid, summarize
    from safecl.grid.specs import parse_seeds, parse_sweep

    seeds = parse_seeds(args.seeds) if args.seeds else None
    overrides = dict(parse_override(text) for text in args.overrides)
    algos = comma_list(args.algos) if args.algos is not None else None
    for name, value in (("--max-parallel", args.max_parallel), ("--processes", args.processes),
                        ("--seeds-per-process", args.seeds_per_process)):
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
    results = args.results or f"results/{args.profile}"
    if not results.strip():
        raise UsageError("--results is empty; give the results folder a name")
    from safecl.studies import get_study

    study = get_study(args.study)
    stages, selection = _selection(study, args, algos, seeds, overrides, sweep_key)
    if args.status:
        specs = [spec for text, value in sweep
                 for spec in _named(study.runs(args.profile, results, stages,
                                               **_with(selection, sweep_key, value)), sweep_key, text)]
        specs = study.order(specs) if study.order else specs
        import pandas as pd

        table, summary = grid_status(specs, results, max_parallel)
        with pd.option_context("display.max_rows", None, "display.width", 160):
            print(table.drop(columns=["robot", "algo"]).to_string(index=False, float_format="{:.1f}".format, na_rep="-"))
        print(summary)
        from safecl.studies.progress import study_progress

        print(f"the {study.name} study as a whole: {study_progress(study, args.profile, results).line()}")
        if study.rule is not None:
            print(_choice_note(study, args.profile, results))
        return
    total = sum(len(study.runs(args.profile, results, stages, **_with(selection, sweep_key, value)))
                for _, value in sweep)
    print(f"{total} runs of the {study.name} study, profile {args.profile!r}, in {results} "
          f"({args.backend} backend, {max_parallel} at once, {processes} "
          f"process{'es' if processes > 1 else ''} each"
          + (f", up to {args.seeds_per_process} seeds a process" if args.seeds_per_process > 1 else "")
          + ")")
    if study.rule is not None:
        print(_choice_note(study, args.profile, results))

    outcomes = []
    for text, value in sweep:
        def run(specs, text=text):
            named = _named(specs, sweep_key, text)
            return run_grid(named, results, backend=args.backend, max_parallel=max_parallel,
                            address=args.address, report_every=args.report_every,
                            seeds_per_process=args.seeds_per_process)
        outcomes += study.train(args.profile, results, run, stages,
                                **_with(selection, sweep_key, value))
    if study.rule is not None and study.recorded_choice(results) is not None:
        print(_choice_note(study, args.profile, results))
    print(summarize(outcomes))
    if any(o.state in ("failed", "busy") for o in outcomes):
        raise SystemExit(1)


LAMBDA_STUDY_FIXED = ("robot", "algo", "seed", "tasks", "ewc_lambda", "eval_every")
"""Config fields the paper's lambda stage sets itself."""


def _selection(study, args, algos, seeds, overrides, sweep_key) -> tuple[tuple[str, ...], dict]:
    """The stages (from ``--lambda-study``) and the keyword selection the study's stages take,
    with one-line errors for options the study does not take."""
    if study.name != "paper" and sweep_key is not None:
        raise UsageError(f"--sweep applies to the paper study; the {study.name} study is fixed")
    for name in study.fixed_fields:
        if name in overrides:
            raise UsageError(f"--set {name}: fixed by the {study.name} study")
    has_lambda = "lambda" in study.stage_names
    if not has_lambda and (args.algos is not None or args.lambda_study != "yes"):
        raise UsageError(f"--algos and --lambda-study do not apply to the {study.name} study "
                         "(PPO+EWC on HalfCheetah, nominal then back)")
    if args.lambda_study == "only":
        stages = ("lambda",)
    elif args.lambda_study == "no":
        stages = tuple(n for n in study.stage_names if n != "lambda")
    else:
        stages = study.stage_names
    if study.name == "paper" and "lambda" in stages:
        fixed = sorted(set(LAMBDA_STUDY_FIXED) & (set(overrides) | {sweep_key}))
        if fixed:
            how = "--sweep" if fixed == [sweep_key] else "--set"
            raise UsageError(f"{how} {', '.join(fixed)}: fixed by the lambda study; add --lambda-study no")
    selection = dict(overrides)
    if "robots" in study.selection:
        selection["robots"] = comma_list(args.robots)
    if "algos" in study.selection and algos is not None:
        selection["algos"] = algos
    if "seeds" in study.selection and seeds is not None:
        selection["seeds"] = seeds
    try:  # an unknown agent or robot fails here, before anything runs
        study.runs(args.profile, args.results or f"results/{args.profile}", stages, **selection)
    except ValueError as error:
        raise UsageError(str(error)) from None
    return stages, selection


def _with(selection: dict, key, value) -> dict:
    return selection if key is None else {**selection, key: value}


def _named(specs, key, text) -> list:
    from safecl.grid.specs import swept

    return list(specs) if key is None else swept(specs, key, text)


def _choice_note(study, profile: str, results: str) -> str:
    """One line: the study's choice as recorded, or what waits for it."""
    from safecl.studies import choice_path

    choice = study.recorded_choice(results)
    where = choice_path(results, study.name)
    if choice is not None:
        return f"{study.name}: the rule's choice is {choice.value} ({where})"
    waiting = [stage.name for stage in study.stages[study.stage_names.index(study.rule.stage) + 1:]]
    return (f"{study.name}: no choice yet: the rule waits for every run of the "
            f"{study.rule.stage} stage" + (f", and the {', '.join(waiting)} stage's runs that "
            "need the choice wait for it" if waiting else "") + f" ({where} once made)")
