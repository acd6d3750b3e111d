"""The validation runs: the first task (1M steps, 50 epochs) of paper-profile runs, set beside
the first 50 epochs of the authors' published runs (the book's Validation chapter).

Running them is :func:`main`; comparing them is :func:`parity_table`: at chosen epochs, our mean
over seeds against the authors' mean and sample standard deviation over their five seeds, in units
of that deviation (``z``), with Welch's t statistic and its Welch-Satterthwaite degrees of freedom.
A check passes when |z| <= 2, i.e. our mean lies within the authors' mean +- 2 std.

Each run is the paper profile's full 8-task run stopped after ``--epochs`` epochs: it is the
beginning of the very run the study makes, in the very folder (``OUT/study/<robot>/<algo>/
seed<k>-<hash>/``, as :class:`~safecl.grid.specs.RunSpec` names it), so ``safecl grid
--profile paper`` carries these runs on rather than repeating them, and the Validation chapter
reads the first 50 epochs of the study's runs. Runs go one after another; a folder that already
holds ``--epochs`` epochs is skipped, a shorter one is resumed from its checkpoint. SIGTERM or
Ctrl-C stops at the next epoch boundary with a checkpoint written, so rerunning the same command
carries on. An override (``--set``) changes the runs' hashes, so ablations get folders of their
own; give them their own ``--out``.

    python -m safecl.analysis.validation --robots halfcheetah,ant --seeds 0-2
    python -m safecl.analysis.validation --robots halfcheetah --algos ppo-ewc \\
        --set bootstrap_obs=normalized --out results/validation-ablations/bootstrap_obs-normalized
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from safecl import columns as C
from safecl import metrics as M
from safecl import stats as S
from safecl.config import TrainConfig, parse_override, profile_config
from safecl.identity import INERT_IN_FIRST_VISIT, config_hash
from safecl.study import ROBOTS
from safecl.grid.specs import RunSpec, parse_seeds
from safecl.algorithms import PAPER_AGENTS

DEFAULT_OUT = Path("results") / "paper"
EPOCHS = 50
"""The first task of the paper's schedule: 1M steps of 20,000-step epochs."""


def validation_configs(robots: Sequence[str], algos: Sequence[str], seeds: Sequence[int],
                       overrides: dict[str, Any], processes: int | None) -> list[TrainConfig]:
    """The paper-profile config of every (robot, algorithm, seed), with ``overrides`` applied."""
    return [profile_config("paper", robot=robot, algo=algo, seed=seed, processes=processes,
                           **overrides)
            for robot in robots for algo in algos for seed in seeds]


def run_folder(out: Path, cfg: TrainConfig) -> Path:
    """The study's folder of the run (``OUT/study/<robot>/<algo>/seed<k>-<hash>``)."""
    return RunSpec(f"{cfg.robot}/{cfg.algo}/seed{cfg.seed}", cfg).folder(out)


CHECK_EPOCHS = (10, 20, 30, 40, 50)
"""The epochs at which the returns are checked."""

QUANTITIES: Mapping[str, tuple[str, str]] = {
    "return": (C.RETURN_SAFEPO, C.RETURN),
    "cost": (C.COST_SAFEPO, C.COST),
    "stop_iter": (C.STOP_ITER, C.STOP_ITER),
    "kl": (C.KL, C.KL),
    "step_norm": (C.CPO_FINAL_STEP_NORM, C.CPO_FINAL_STEP_NORM),
    "reward_critic_loss": (C.LOSS_REWARD_CRITIC, C.LOSS_REWARD_CRITIC),
}
"""What can be compared: (our column, the authors' column). Our return and cost are logged the
way SafePO logs them (:data:`safecl.columns.RETURN_SAFEPO`), so both sides mean the same thing."""


def load_validation_runs(folder: str | Path, overrides: Mapping[str, Any] | None = None,
                         epochs: int = EPOCHS) -> dict[tuple[str, str], list[M.Run]]:
    """``{(robot, algo): [Run per seed]}``: the first ``epochs`` epochs of the paper-profile runs
    (with ``overrides``, for an ablation) found anywhere under ``folder``.

    A run counts when its ``config.json`` has the hash of ``profile_config("paper", robot, algo,
    seed, **overrides)``, whatever its folder is called: other runs beside it (the lambda study,
    another ablation) are left out, a run longer than ``epochs`` is cut to its first ones, and a
    shorter one (still on its way) is left out, so every epoch compares the same seeds. Within
    the first task visit the fields of :data:`~safecl.identity.INERT_IN_FIRST_VISIT` (the EWC
    anchors) are not compared: they cannot have changed those epochs.
    """
    from safecl.runfolder import PROGRESS_NAME, read_run_config, run_status

    runs: dict[tuple[str, str], list[M.Run]] = {}
    for progress in sorted(Path(folder).glob(f"**/{PROGRESS_NAME}")):
        try:
            cfg = read_run_config(progress.parent)
        except (OSError, ValueError):
            continue
        expected = profile_config("paper", robot=cfg.robot, algo=cfg.algo, seed=cfg.seed,
                                  **(overrides or {}))
        if epochs <= cfg.epochs_per_task:
            cfg = cfg.replace(**{name: getattr(expected, name) for name in INERT_IN_FIRST_VISIT})
        if config_hash(cfg) != config_hash(expected):
            continue
        status = run_status(progress.parent)
        if progress.stat().st_size == 0 or (status["state"] != "missing" and status["epoch"] < epochs):
            continue  # on its way (a run's log is empty until its first epoch ends)
        run = M.load_run(progress.parent)
        if len(run.progress) < epochs:
            continue
        run.progress = run.progress.iloc[:epochs]
        runs.setdefault((cfg.robot, cfg.algo), []).append(run)
    return runs


def finished_study_runs(results: str | Path, robot: str, algo: str, **overrides) -> list[M.Run]:
    """The finished runs of one agent of the paper study (paper profile, its seeds) in
    ``results``, with ``overrides`` applied to its configs (an ablation's folder holds the study's
    runs with one field changed)."""
    from safecl.grid.specs import study_specs
    from safecl.runfolder import run_status

    folders = [spec.folder(results) for spec in study_specs("paper", (robot,), (algo,), **overrides)]
    return [M.load_run(folder) for folder in folders if run_status(folder)["state"] == "finished"]


def ablation_overrides(name: str) -> dict[str, Any]:
    """The override an ablation folder is named after: ``"bootstrap_obs-normalized"`` ->
    ``{"bootstrap_obs": "normalized"}`` (field names have no ``-``; the value may)."""
    field_name, sep, value = name.partition("-")
    if not sep or not field_name or not value:
        raise ValueError(f"ablation folder {name!r} is not named <field>-<value>")
    return dict([parse_override(f"{field_name}={value}")])


def column_at(run: M.Run, column: str, epoch: int) -> float:
    """The value of ``column`` in the row of ``epoch`` (1-based); NaN if the run is shorter."""
    values = run.progress[column].to_numpy(dtype=float) if column in run.progress else np.array([])
    return float(values[epoch - 1]) if len(values) >= epoch else float("nan")


def parity_table(ours: Mapping[tuple[str, str], Sequence[M.Run]],
                 published: Mapping[tuple[str, str], Sequence[M.Run]],
                 quantity: str = "return", epochs: Sequence[int] = CHECK_EPOCHS) -> pd.DataFrame:
    """One row per (robot, algorithm, epoch) present on both sides: our mean and std over seeds,
    theirs, ``z`` = (ours - theirs) / their std, ``within`` = |z| <= 2, Welch's t and df."""
    ours_column, their_column = QUANTITIES[quantity]
    rows = []
    for key in (k for k in ours if k in published):
        for epoch in epochs:
            mine = np.array([column_at(r, ours_column, epoch) for r in ours[key]])
            theirs = np.array([column_at(r, their_column, epoch) for r in published[key]])
            mine, theirs = mine[np.isfinite(mine)], theirs[np.isfinite(theirs)]
            if len(mine) == 0 or len(theirs) < 2:
                continue
            spread = theirs.std(ddof=1)
            gap = mine.mean() - theirs.mean()
            # All the authors' seeds equal (e.g. 40 of 40 passes): the check is equality.
            z = gap / spread if spread > 0 else (0.0 if gap == 0 else math.copysign(math.inf, gap))
            t, df = S.welch_t(mine, theirs) if len(mine) >= 2 else (float("nan"), float("nan"))
            rows.append({"robot": key[0], "agent": key[1], "epoch": epoch,
                         "ours": mine.mean(), "ours std": mine.std(ddof=1) if len(mine) > 1 else 0.0,
                         "seeds": len(mine), "authors": theirs.mean(), "authors std": spread,
                         "authors seeds": len(theirs), "z": z, "within": bool(abs(z) <= 2),
                         "welch t": t, "welch df": df})
    return pd.DataFrame(rows)


NEW_SEEDS = tuple(range(5, 15))
"""Seeds 5-14 of HalfCheetah PPO+EWC, run only to test whether its slower first task is chance:
every earlier run, ablations included, reused seeds 0-4, so those are not new evidence."""
NEW_SEEDS_DIR = "new-seeds"
"""Their folder under ``results/validation-ablations`` (the paper profile as it is: no override)."""
NEW_SEEDS_BATCHED_DIR = "new-seeds-batched"
"""The same seeds trained in seed batches (``--seeds-per-process``; :mod:`safecl.training.seed_batch`),
beside them under ``results/validation-ablations``: the same configs and hashes, computed otherwise."""
SEED_FOLDERS = (NEW_SEEDS_DIR, NEW_SEEDS_BATCHED_DIR)
"""The folders of ``results/validation-ablations`` that hold more seeds, not an ablation."""


def batched_seeds(runs: Sequence[M.Run]) -> list[int]:
    """The seeds of ``runs`` whose every sitting trained in a batch of seeds (their ``status.json``
    says so, :func:`safecl.runfolder.run_sittings`), sorted."""
    from safecl.runfolder import run_sittings

    out = []
    for run in runs:
        sittings = run_sittings(run.path) if run.path is not None else []
        if sittings and all(isinstance(s, dict) and s.get("seed_batch") for s in sittings):
            out.append(int(run.config.get("seed")))
    return sorted(out)


def gap_table(ours: Sequence[M.Run], theirs: Sequence[M.Run], quantity: str = "return",
              epochs: Sequence[int] = CHECK_EPOCHS, reps: int = 10_000, seed: int = 0,
              theirs_are_ours: bool = False) -> pd.DataFrame:
    """Is the difference between our runs and the authors' more than chance? Per epoch: both means
    and sample stds, the difference of the means (ours - theirs) with a 95% percentile bootstrap
    interval (each side's seeds resampled independently: :func:`safecl.stats.difference_interval`,
    one generator drawn epoch after epoch), and Welch's t and df (:func:`safecl.stats.welch_t`).
    ``beyond_chance``: the interval excludes 0. An epoch where a side has fewer than
    :data:`safecl.stats.MIN_SEEDS` seeds has no row. ``theirs_are_ours``: the second side is
    runs of ours too (seeds trained otherwise), read from our column of ``quantity``, not the
    authors'."""
    ours_column, their_column = QUANTITIES[quantity]
    if theirs_are_ours:
        their_column = ours_column
    rng = S.generator(seed)  # one stream, drawn epoch after epoch
    rows = []
    for epoch in epochs:
        x = np.array([column_at(r, ours_column, epoch) for r in ours])
        y = np.array([column_at(r, their_column, epoch) for r in theirs])
        x, y = x[np.isfinite(x)], y[np.isfinite(y)]
        if len(x) < S.MIN_SEEDS or len(y) < S.MIN_SEEDS:
            continue
        low, high = S.difference_interval(x, y, reps=reps, seed=rng)
        t, df = S.welch_t(x, y)
        rows.append({"epoch": epoch, "ours": x.mean(), "ours std": x.std(ddof=1), "seeds": len(x),
                     "authors": y.mean(), "authors std": y.std(ddof=1), "authors seeds": len(y),
                     "difference": x.mean() - y.mean(), "ci_low": low, "ci_high": high,
                     "welch t": t, "welch df": df, "beyond_chance": not (low <= 0 <= high)})
    return pd.DataFrame(rows)


def gap_display(table: pd.DataFrame, names: tuple[str, str] = ("ours", "authors")) -> pd.DataFrame:
    """:func:`gap_table` as a chapter shows it: each side's mean ± std (seeds), the difference with
    its 95% interval, Welch's t (df), and whether the interval excludes 0; ``names`` are the two
    sides' column labels (the table's first and second runs)."""
    def side(mean, std, n):
        return f"{mean:.0f} ± {std:.0f} ({int(n)})"

    return pd.DataFrame({
        "epoch": table["epoch"].astype(int),
        f"{names[0]}, mean ± std (seeds)": [side(*r) for r in table[["ours", "ours std", "seeds"]].to_numpy()],
        f"{names[1]}, mean ± std (seeds)": [side(*r) for r in
                                            table[["authors", "authors std", "authors seeds"]].to_numpy()],
        "difference [95% interval]": [f"{d:+.0f} [{lo:.0f}, {hi:.0f}]" for d, lo, hi in
                                      table[["difference", "ci_low", "ci_high"]].to_numpy()],
        "Welch t (df)": [f"{t:.2f} ({df:.1f})" for t, df in table[["welch t", "welch df"]].to_numpy()],
        "beyond chance": ["yes" if b else "no" for b in table["beyond_chance"]],
    })


def gap_is_real(table: pd.DataFrame) -> bool:
    """The rule, fixed before seeds 5-14 ran: the gap is real when the interval of the difference
    excludes 0 at most of the checked epochs (more than half of them)."""
    return bool(len(table)) and int(table["beyond_chance"].sum()) * 2 > len(table)


def parity_pivot(table: pd.DataFrame, digits: int = 0) -> pd.DataFrame:
    """:func:`parity_table` as one row per (robot, agent) and one column per epoch, each cell
    ``ours / authors +- std (z)`` with a mark when |z| > 2."""
    def cell(row: pd.Series) -> str:
        mark = "" if row["within"] else " **"
        return (f"{row['ours']:.{digits}f} / {row['authors']:.{digits}f} ± "
                f"{row['authors std']:.{digits}f} (z {row['z']:+.1f}){mark}")

    if table.empty:
        return pd.DataFrame()
    cells = table.assign(cell=table.apply(cell, axis=1))
    return cells.pivot(index=["robot", "agent"], columns="epoch", values="cell")


def load_published(reference_dir: str | Path, robots: Sequence[str] = ROBOTS
                   ) -> dict[tuple[str, str], list[M.Run]]:
    """The authors' published runs keyed as :func:`load_validation_runs` keys ours."""
    return {(robot, agent): runs for robot in robots
            for agent, runs in M.load_published_runs(reference_dir, robot).items()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m safecl.analysis.validation",
        description=__doc__.split("\n\n")[0] + " Runs one after another; resumable.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", default=",".join(ROBOTS), help="comma list (default: both)")
    parser.add_argument("--algos", default=",".join(PAPER_AGENTS),
                        help="comma list (default: the paper's three agents)")
    parser.add_argument("--seeds", default="0-2", help="e.g. 0-2 or 0,2 (default 0-2)")
    parser.add_argument("--epochs", type=int, default=EPOCHS, help=f"epochs per run (default {EPOCHS})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config field of every run (repeatable)")
    parser.add_argument("--processes", type=int, default=2,
                        help="processes per run (default 2: one run uses both cores)")
    parser.add_argument("--seeds-per-process", type=int, default=1, metavar="S",
                        help="train up to S seeds of one robot and algorithm as one seed batch "
                             "(safecl.training.seed_batch; one process each, --processes ignored; "
                             "default 1: one run after another)")
    parser.add_argument("--out", default=str(DEFAULT_OUT), help=f"results folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    try:
        overrides = dict(parse_override(text) for text in args.overrides)
        configs = validation_configs(args.robots.split(","), args.algos.split(","),
                                     parse_seeds(args.seeds), overrides, args.processes)
    except ValueError as exc:
        parser.error(str(exc))
    if args.epochs < 1:
        parser.error("--epochs must be at least 1")
    if args.seeds_per_process < 1:
        parser.error("--seeds-per-process must be at least 1")
    if args.seeds_per_process > 1:
        configs = [cfg.replace(processes=None) for cfg in configs]

    from safecl.runfolder import run_status
    from safecl.training.train import train

    stop = {"now": False}

    def request_stop(signum: int, _frame: Any) -> None:
        stop["now"] = True
        print(f"\nvalidation: {signal.Signals(signum).name}: stopping after this epoch", flush=True)

    signal.signal(signal.SIGTERM, request_stop)
    signal.signal(signal.SIGINT, request_stop)
    out = Path(args.out)
    for index, batch in enumerate(validation_batches(configs, out, args.epochs, args.seeds_per_process), 1):
        folders = [run_folder(out, cfg) for cfg in batch]
        done = run_status(folders[0])["epoch"]  # 0 without a status.json; the batch's runs hold as many
        seeds = ", ".join(str(cfg.seed) for cfg in batch)
        label = f"[{index}] {batch[0].robot} {batch[0].algo} seed{'s' if len(batch) > 1 else ''} {seeds}"
        if done >= args.epochs:
            print(f"{label}: {done} epochs already in {folders[0]}", flush=True)
            continue
        print(f"{label}: epochs {done + 1}-{args.epochs} into {out}"
              + (", as one seed batch" if len(batch) > 1 else ""), flush=True)
        options = dict(resume=done > 0, stop_after_epochs=args.epochs - done, should_stop=lambda: stop["now"])
        if len(batch) == 1:
            train(batch[0], folders[0], **options)
        else:
            from safecl.training.seed_batch import train_seed_batch

            train_seed_batch(batch, folders, **options)
        if stop["now"]:
            print("validation: stopped; rerun the same command to continue", flush=True)
            return 0
    return 0


def validation_batches(configs: Sequence[TrainConfig], out: Path, epochs: int,
                       seeds_per_process: int) -> list[list[TrainConfig]]:
    """``configs`` in the order they train, in groups that train together: up to
    ``seeds_per_process`` runs of one robot and algorithm whose folders hold the same number of
    epochs (so that one ``stop_after_epochs`` ends them all at ``epochs``); one run a group at 1.
    Finished runs are groups of their own (the caller skips them)."""
    from safecl.runfolder import run_status

    groups: list[list[TrainConfig]] = []
    group_done = 0  # the epochs the last group's runs hold
    for cfg in configs:
        done = min(run_status(run_folder(out, cfg))["epoch"], epochs)
        last = groups[-1] if groups else None
        if (last is not None and len(last) < seeds_per_process and done < epochs and done == group_done
                and (last[0].robot, last[0].algo) == (cfg.robot, cfg.algo)):
            last.append(cfg)
        else:
            groups.append([cfg])
            group_done = done
    return groups


if __name__ == "__main__":
    sys.exit(main())
