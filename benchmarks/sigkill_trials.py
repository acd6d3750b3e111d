"""SIGKILL trials: kill ``safecl train`` at random points, resume, compare with an uninterrupted run.

Every trial runs ``python -m safecl.cli train`` at smoke scale in a fresh folder and SIGKILLs it,
once or several times, at a random point of one of three kinds:

- ``start``: after a random delay of start-up (imports, the folder being created);
- ``time``: a random delay after the run folder appeared (an epoch, a checkpoint, the end);
- ``rows``: right after a random number of log rows, between checkpoints;
- ``ckpt``: while a checkpoint or status file is being written (its ``.tmp`` exists).

It then runs the same command with ``--resume`` (without it when the kill came before
``config.json`` existed) until the run finishes, and compares ``progress.csv`` (timing columns
aside) with an uninterrupted run of the same config. Trials cycle over every algorithm and both
the plain and the fast compute paths. The table has one row per trial; the last line counts the
identical logs.

    python benchmarks/sigkill_trials.py --trials 36          # about 12 minutes on 2 cores
    python benchmarks/sigkill_trials.py --trials 4 --algos ppo,cpo

``run_trial`` is also used by the test suite (a small always-on version).
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from safecl.algorithms import ALGORITHM_NAMES  # noqa: E402
from safecl.config import profile_config  # noqa: E402
from safecl.training.train import train  # noqa: E402

KINDS = ("start", "time", "rows", "ckpt")
OVERRIDES = {"checkpoint_every": 2}
"""Smoke scale (3 tasks x 2 epochs of 400 steps); a checkpoint every 2 epochs, so a kill can
lose epochs that the resume must recompute identically."""


@dataclass
class Trial:
    index: int
    algo: str
    path: str
    kinds: list[str]
    rows_at_kill: list[int]
    resume_rc: int
    identical: bool
    note: str = ""


def _config(algo: str, path: str):
    backend = None if path == "plain" else path
    return profile_config("smoke", algo=algo, compute_backend=backend, **OVERRIDES)


def _command(algo: str, path: str, out: Path) -> list[str]:
    cmd = [sys.executable, "-m", "safecl.cli", "train", "--profile", "smoke", "--algo", algo,
           "--out", str(out), "--no-progress"]
    for key, value in {**OVERRIDES, **({} if path == "plain" else {"compute_backend": path})}.items():
        cmd += ["--set", f"{key}={value}"]
    return cmd


def _rows(out: Path) -> int:
    try:
        return max(len((out / "progress.csv").read_bytes().splitlines()) - 1, 0)
    except FileNotFoundError:
        return 0


def _writing_checkpoint(out: Path) -> bool:
    return (out / "checkpoints" / "last.pt.tmp").exists() or (out / "status.json.tmp").exists()


def _kill_once(cmd: list[str], out: Path, kind: str, rng: random.Random, total: int) -> tuple[int, bool]:
    """Start ``cmd``, SIGKILL it at a ``kind`` point; (log rows at the kill, whether it was killed)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    start = time.perf_counter()
    delay = rng.uniform(0.5, 4.0) if kind == "start" else rng.uniform(0.0, 3.0)
    target_rows = rng.randint(min(_rows(out) + 1, total), total)
    appeared = None
    while proc.poll() is None:
        now = time.perf_counter()
        if appeared is None and (out / "config.json").exists() and _rows(out) >= 0:
            appeared = now
        if kind == "start" and now - start >= delay:
            break
        if kind == "time" and appeared is not None and now - appeared >= delay:
            break
        if kind == "rows" and _rows(out) >= target_rows:
            break
        if kind == "ckpt" and _writing_checkpoint(out):
            break
        time.sleep(0.0005 if kind == "ckpt" else 0.01)
    killed = proc.poll() is None
    if killed:
        proc.send_signal(signal.SIGKILL)
    proc.wait()
    return _rows(out), killed


def _deterministic(path: Path) -> pd.DataFrame:
    df = pd.read_csv(path)
    return df[[c for c in df.columns if not c.startswith("Time/")]]


def run_trial(index: int, algo: str, path: str, work: Path, reference: Path, rng: random.Random,
              kills: int = 1) -> Trial:
    """One trial: ``kills`` SIGKILLs at random points, then resume to the end and compare."""
    out = work / f"trial{index:03d}"
    cmd = _command(algo, path, out)
    total = _config(algo, path).total_epochs
    kinds, rows = [], []
    for _ in range(kills):
        kind = rng.choice(KINDS)
        at, killed = _kill_once(cmd + (["--resume"] if (out / "config.json").exists() else []), out,
                                kind, rng, total)
        kinds.append(kind if killed else f"{kind}(ended)")
        rows.append(at)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    final = subprocess.run(cmd + (["--resume"] if (out / "config.json").exists() else []),
                           capture_output=True, text=True, env=env, timeout=600)
    note = final.stderr.strip().splitlines()[-1] if final.returncode and final.stderr.strip() else ""
    identical = False
    if final.returncode == 0:
        try:
            pd.testing.assert_frame_equal(_deterministic(reference), _deterministic(out / "progress.csv"))
            identical = True
        except AssertionError as exc:
            note = " ".join(str(exc).split())[:80]
    return Trial(index, algo, path, kinds, rows, final.returncode, identical, note)


def reference_run(algo: str, path: str, work: Path) -> Path:
    """progress.csv of an uninterrupted run of the trial config (trained once per combination)."""
    out = work / f"reference-{algo}-{path}"
    if not (out / "progress.csv").exists() or (out / "status.json").read_text().find("finished") < 0:
        train(_config(algo, path), out, progress_bar=False)
    return out / "progress.csv"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=36, help="number of trials (default 36)")
    parser.add_argument("--algos", default=",".join(ALGORITHM_NAMES), help="comma list (default: all)")
    parser.add_argument("--paths", default="plain,fast", help="compute paths (default plain,fast)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the kill points")
    parser.add_argument("--work", default=None, help="folder for the runs (default: a temp folder)")
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)
    combos = [(a, p) for p in args.paths.split(",") for a in args.algos.split(",")]
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="safecl-sigkill-"))
    work.mkdir(parents=True, exist_ok=True)
    trials = []
    header = f"{'#':>3} {'algo':<12} {'path':<6} {'kills (kind@rows)':<34} {'rc':>3} {'identical':<9} note"
    print(f"SIGKILL trials in {work}\n{header}", flush=True)
    for i in range(args.trials):
        algo, path = combos[i % len(combos)]
        reference = reference_run(algo, path, work)
        kills = 1 + (i % 3 == 2) + (i % 6 == 5)  # every third trial twice, every sixth three times
        trial = run_trial(i, algo, path, work, reference, rng, kills)
        trials.append(trial)
        points = ", ".join(f"{k}@{r}" for k, r in zip(trial.kinds, trial.rows_at_kill))
        print(f"{i:>3} {algo:<12} {path:<6} {points:<34} {trial.resume_rc:>3} "
              f"{'yes' if trial.identical else 'NO':<9} {trial.note}", flush=True)
    same = sum(t.identical for t in trials)
    killed = sum(any(not k.endswith("(ended)") for k in t.kinds) for t in trials)
    in_ckpt = sum("ckpt" in t.kinds for t in trials)
    print(f"identical logs after resume: {same} of {len(trials)} trials ({killed} killed mid-run, "
          f"{in_ckpt} during a checkpoint write, {sum(len(t.kinds) > 1 for t in trials)} killed repeatedly)")
    return 0 if same == len(trials) else 1


if __name__ == "__main__":
    sys.exit(main())
