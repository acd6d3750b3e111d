"""Which grid layout runs the paper study fastest on this machine: k runs at once with one process
each, or one run at a time with ``processes=k``.

For each (robot, algorithm) of ``--runs`` this trains real paper-profile runs (``safecl train
--profile paper --stop-after-epochs E``) into a scratch folder, in two layouts:

- ``parallel``: the runs two at a time (pairs of ``--runs``, in order), ``processes=1`` each,
  one torch thread each: what ``safecl grid --max-parallel 2`` does;
- ``single``: one run at a time with ``processes=2``: the envs stepped by two processes and the
  critics' minibatch steps in a second one.

The benchmark watches each run's ``progress.csv`` and stamps every epoch's end with the wall
clock, so it measures steady state: once every run of the layout is past its first ``--warmup``
epochs (which compile), the runs go on for ``--window`` seconds and are stopped with SIGTERM;
only the epochs that end inside that window count. From the per-epoch wall times it estimates the paper study's wall time in each
layout (30 runs x 400 epochs plus the lambda study's 6 x 100, PPO+EWC timed as Safe EWC: the
same update plus nothing). It writes ``<out-dir>/<date>-<cores>core-grid-layout.json`` and
prints a table.

``--from RUN_DIR ...`` measures late epochs instead: each given run folder (e.g. a paper run at
epoch 250, where PPO's KL early stop no longer cuts its 40 passes short) is copied into the
scratch folder and resumed there, in both layouts (a pair is two copies of consecutive folders).

Usage: ``python benchmarks/grid_layout.py [--window 60] [--warmup 2] [--from DIR DIR]``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEFAULT_RUNS = ("ant/cpo", "ant/safe-ewc", "halfcheetah/cpo", "halfcheetah/safe-ewc")
STUDY_EPOCHS = 400
LAMBDA_EPOCHS = 100
LAMBDA_RUNS = 6
SEEDS = 5


def _start(robot: str, algo: str, folder: Path, epochs: int, processes: int,
           source: Path | None = None) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    seed = "0"
    if source is not None:  # resume a copy of a run part-way through
        shutil.copytree(source, folder, ignore=shutil.ignore_patterns(".lock"))
        seed = str(json.loads((source / "config.json").read_text())["seed"])
    cmd = [sys.executable, "-m", "safecl.cli", "train", "--profile", "paper", "--robot", robot,
           "--algo", algo, "--seed", seed, "--out", str(folder), "--stop-after-epochs", str(epochs),
           "--no-progress", "--set", f"processes={processes}"]
    if source is not None:
        cmd.append("--resume")
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _epochs_logged(folder: Path, start: int = 0) -> int:
    try:
        with open(folder / "progress.csv") as f:
            return max(sum(1 for _ in f) - 1 - start, 0)
    except FileNotFoundError:
        return 0


def _watch(procs: dict[str, tuple[subprocess.Popen, Path, int]], warmup: int,
           window: float) -> tuple[dict[str, list[float]], float]:
    """Wall-clock time at which each run's epochs ended (polled every 0.2 s), and the start of
    the steady window: once every run is past its ``warmup`` epochs, the runs go on for
    ``window`` seconds and are then stopped with SIGTERM (they checkpoint and exit)."""
    stamps: dict[str, list[float]] = {name: [] for name in procs}
    t0 = time.perf_counter()
    steady_from = None
    while True:
        alive = False
        for name, (proc, folder, start) in procs.items():
            n = _epochs_logged(folder, start)
            while len(stamps[name]) < n:
                stamps[name].append(time.perf_counter() - t0)
            alive |= proc.poll() is None
        now = time.perf_counter() - t0
        if steady_from is None and all(len(s) >= warmup for s in stamps.values()):
            steady_from = now
        if steady_from is not None and now > steady_from + window:
            for proc, _, _ in procs.values():
                if proc.poll() is None:
                    proc.send_signal(signal.SIGTERM)
        if not alive:
            break
        time.sleep(0.2)
    for name, (proc, _, _) in procs.items():
        if proc.returncode not in (0, 143, -signal.SIGTERM):
            raise SystemExit(f"grid_layout: {name} failed: {proc.stderr.read().decode()[-800:]}")
    if steady_from is None:
        raise SystemExit("grid_layout: a run ended before its warm-up; raise --epochs")
    return stamps, steady_from


def _epoch_seconds(stamps: list[float], lo: float, hi: float) -> float:
    """Mean seconds per epoch of the epochs that ended inside the window [lo, hi]."""
    inside = [t for t in stamps if lo <= t <= hi]
    if len(inside) < 2:
        raise SystemExit("grid_layout: too few epochs in the steady window; raise --epochs")
    return (inside[-1] - inside[0]) / (len(inside) - 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", default=",".join(DEFAULT_RUNS),
                        help="robot/algo list, an even number (pairs run together)")
    parser.add_argument("--epochs", type=int, default=100, help="most epochs per run")
    parser.add_argument("--window", type=float, default=60.0,
                        help="seconds measured once every run of a layout is past its warm-up")
    parser.add_argument("--warmup", type=int, default=2, help="epochs dropped (compilation)")
    parser.add_argument("--from", dest="sources", nargs="+", type=Path, default=None,
                        metavar="RUN_DIR", help="resume copies of these run folders instead")
    parser.add_argument("--out-dir", default=str(Path(__file__).parent / "results"))
    args = parser.parse_args()
    sources: dict[str, Path] = {}
    from_epochs: dict[str, int] = {}
    if args.sources:
        runs = []
        for i, src in enumerate(args.sources):
            cfg = json.loads((src / "config.json").read_text())
            name = f"{cfg['robot']}/{cfg['algo']}#{i}"
            sources[name] = src
            from_epochs[name] = json.loads((src / "status.json").read_text())["epoch"]
            runs.append(name)
    else:
        runs = [r.strip() for r in args.runs.split(",")]
    if len(runs) % 2:
        parser.error("--runs needs an even number of runs")
    cores = os.cpu_count() or 1
    per_epoch: dict[str, dict[str, float]] = {"parallel": {}, "single": {}}
    with tempfile.TemporaryDirectory(prefix="safecl-layout-") as tmp:
        for i in range(0, len(runs), 2):
            pair = runs[i:i + 2]
            print(f"grid_layout: parallel, {' + '.join(pair)} ...", flush=True)
            procs = {}
            for name in pair:
                robot, algo = name.split("#")[0].split("/")
                folder = Path(tmp) / "parallel" / name
                proc = _start(robot, algo, folder, args.epochs, 1, sources.get(name))
                procs[name] = (proc, folder, _epochs_logged(folder))
            stamps, lo = _watch(procs, args.warmup, args.window)
            hi = min(s[-1] for s in stamps.values())  # neither stopped yet
            for name in pair:
                per_epoch["parallel"][name] = _epoch_seconds(stamps[name], lo, hi)
        for name in runs:
            print(f"grid_layout: single, {name} ...", flush=True)
            robot, algo = name.split("#")[0].split("/")
            folder = Path(tmp) / "single" / name
            proc = _start(robot, algo, folder, args.epochs, 2, sources.get(name))
            stamps, lo = _watch({name: (proc, folder, _epochs_logged(folder))}, args.warmup, args.window)
            per_epoch["single"][name] = _epoch_seconds(stamps[name], lo, stamps[name][-1])

    def study_hours(layout: str) -> float:
        t = per_epoch[layout]
        seconds = 0.0
        for robot in ("ant", "halfcheetah"):
            cpo, ppo = t.get(f"{robot}/cpo"), t.get(f"{robot}/safe-ewc")
            if cpo is None or ppo is None:
                return float("nan")
            seconds += SEEDS * STUDY_EPOCHS * (cpo + 2 * ppo)  # CPO, PPO+EWC, Safe EWC
            if robot == "halfcheetah":
                seconds += LAMBDA_RUNS * LAMBDA_EPOCHS * ppo
        # parallel: two runs share the machine, each epoch time already includes the sharing
        return seconds / (2 if layout == "parallel" else 1) / 3600

    doc = {
        "made_at": datetime.datetime.now().isoformat(timespec="seconds"),
        "cores": cores, "window_s": args.window, "warmup": args.warmup,
        "seconds_per_epoch": per_epoch,
        "study_hours": {layout: study_hours(layout) for layout in per_epoch},
        "load_end": os.getloadavg(),
    }
    print(f"\n{'run':<24}{'parallel s/epoch':>18}{'single s/epoch':>16}{'study steps/s (par/single)':>30}")
    for name in runs:
        p, s = per_epoch["parallel"][name], per_epoch["single"][name]
        print(f"{name:<24}{p:>18.2f}{s:>16.2f}{2 * 20000 / p:>15.0f} / {20000 / s:<.0f}")
    for layout, hours in doc["study_hours"].items():
        print(f"paper study, {layout} layout: {hours:.1f} h (all 36 runs from scratch)")
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    suffix = "-late" if sources else ""
    target = out / f"{datetime.date.today().isoformat()}-{cores}core-grid-layout{suffix}.json"
    if sources:
        doc["from"] = {name: {"run": str(src), "epoch": from_epochs[name]} for name, src in sources.items()}
    target.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
