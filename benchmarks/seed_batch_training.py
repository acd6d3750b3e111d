"""Per-seed training time of a batch of S seeds against today's one run per process.

Issue 36's measurement, side by side in one call: for each agent (HalfCheetah PPO, HalfCheetah
PPO+EWC with the working EWC, Ant PPO: the paper's config, ``compute_backend`` as the profile
sets it) and each S, it trains S runs that differ only in seed, for a short task sequence at the
paper's epoch size (``--epochs-per-task`` epochs on nominal, then as many on back, so that the
EWC penalty is live in the second visit), S = 1 through
:func:`~safecl.training.train.train` (today's backend) and S > 1 through
:func:`~safecl.training.seed_batch.train_seed_batch`. Every point runs in a fresh process (its
memory and compiled graphs its own), one torch thread, as a grid worker.

Early in a run PPO's KL stop rarely fires, so the timed epochs run nearly all 40 passes (a
working EWC's runs do so throughout; the paper's PPO runs stop earlier later on): the run-hours
are those of a run whose every epoch is like the timed ones, and the JSON records the passes.

What it reports per point, from the runs' own logs (``Time/*``, a batched run's ``Time/Update``
being its share of the batch's update): the seconds per epoch per seed of the second visit's
epochs (median over seeds and repeats, and the range over repeats), split into env, inference
and update; those as run-hours of a 400-epoch run; the peak resident memory of the process per
seed; and the ratio to S = 1 and to the single-core floor (8 million steps at the rate of bare
``mj_step``, ``benchmarks/raw_env_rate.py``'s lowest level). S = 1 must come first in
``--seeds`` (the ratios are to it). Numbers mean something on an idle machine only; the JSON
records the load average before and after, and is rewritten after every point.

Usage: ``python benchmarks/seed_batch_training.py [--seeds 1,2,4,8] [--agents hc-ppo,hc-working-ewc,ant-ppo]
[--epochs-per-task 3] [--repeats 3] [--json PATH]``; by default it writes
``benchmarks/results/<date>-<cores>core-seed-batch.json``, which the Performance chapter shows.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

AGENTS = {
    "hc-ppo": ("halfcheetah", "ppo", {}),
    "hc-working-ewc": ("halfcheetah", "ppo-ewc", {"ewc_anchor": "frozen", "ewc_lambda": 5.0}),
    "ant-ppo": ("ant", "ppo", {}),
}
"""The agents measured: (robot, algorithm, config fields beyond the paper profile's). The working
EWC's lambda is the working-EWC study's recorded choice (``results/paper/choices/working-ewc.json``)."""

PAPER_EPOCHS = 400
PAPER_STEPS = 8_000_000


def _point(agent: str, seeds: int, epochs_per_task: int, out: Path, backend: str) -> dict:
    """Train one point in this process and read its logs (called in a child process)."""
    import pandas as pd
    import torch

    from safecl import columns as C
    from safecl.config import profile_config

    torch.set_num_threads(1)
    robot, algo, extra = AGENTS[agent]
    base = profile_config("paper", robot=robot, algo=algo, **extra)
    if backend != "profile":
        base = base.replace(compute_backend=backend)
    base = base.replace(tasks=("nominal", "back"), steps_per_task=epochs_per_task * base.steps_per_epoch,
                        torch_threads=1)
    cfgs = [base.replace(seed=seed) for seed in range(seeds)]
    folders = [out / f"seed{seed}" for seed in range(seeds)]
    start = time.perf_counter()
    if seeds == 1:
        from safecl.training.train import train

        train(cfgs[0], folders[0], progress_bar=False)
    else:
        from safecl.training.seed_batch import train_seed_batch

        train_seed_batch(cfgs, folders, progress_bar=False)
    wall = time.perf_counter() - start
    columns = {"total": C.TIME_TOTAL, "env": C.TIME_ENV, "inference": C.TIME_INFERENCE,
               "update": C.TIME_UPDATE}
    per_seed = {name: [] for name in columns}
    passes = []
    for folder in folders:
        df = pd.read_csv(folder / "progress.csv")
        second = df[df[C.EPOCH] > epochs_per_task]  # the second visit: EWC live
        for name, column in columns.items():
            per_seed[name].append(float(second[column].mean()))
        passes.append(float(second[C.STOP_ITER].mean()))
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"seconds_per_epoch": {k: statistics.median(v) for k, v in per_seed.items()},
            "passes": statistics.median(passes), "wall_seconds": wall,
            "peak_mib_per_seed": peak_kib / 1024 / seeds, "compute_backend": base.compute_backend}


def _floor_steps_per_second(robot: str, steps: int = 20_000) -> float:
    """Bare ``mj_step`` control steps per second (``benchmarks/raw_env_rate.py``'s lowest level:
    frame_skip physics steps and the post-constraint pass), random actions, this process."""
    import numpy as np

    sys.path.insert(0, str(Path(__file__).parent))
    from raw_env_rate import _rate_mujoco

    from safecl.envs import make_env

    env = make_env(robot)
    model, data = env.unwrapped.model, env.unwrapped.data
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, model.nu))
    return _rate_mujoco(model, data, env.unwrapped.frame_skip, actions)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="1,2,4,8", help="the batch sizes S (default 1,2,4,8)")
    parser.add_argument("--agents", default=",".join(AGENTS), help=f"comma list of {', '.join(AGENTS)}")
    parser.add_argument("--epochs-per-task", type=int, default=3,
                        help="epochs on nominal, then as many on back (default 3; the second visit is timed)")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of every point (default 3)")
    parser.add_argument("--json", default=None,
                        help="write the results here (default benchmarks/results/<date>-<cores>core-seed-batch.json, "
                        "which the Performance chapter reads)")
    parser.add_argument("--backend", default="profile",
                        help="compute_backend of every run: fast, compiled, or profile (the paper profile's, default)")
    parser.add_argument("--_point", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args._point:
        agent, seeds, epochs, backend = args._point
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps(_point(agent, int(seeds), int(epochs), Path(tmp), backend)))
        return

    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    from safecl.reporting.bench import machine_info

    machine = machine_info()
    suffix = "" if args.backend == "profile" else f"-{args.backend}"
    name = f"{time.strftime('%Y-%m-%d')}-{machine['cores']}core-seed-batch{suffix}.json"
    out = Path(args.json) if args.json else Path(__file__).parent / "results" / name
    result = {"machine": machine, "made_at": time.strftime("%Y-%m-%d %H:%M"), "load_before": os.getloadavg(),
              "load_after": None, "epochs_per_task": args.epochs_per_task, "repeats": args.repeats, "rows": []}
    rows = result["rows"]
    for agent in args.agents.split(","):
        robot = AGENTS[agent][0]
        floor_hours = PAPER_STEPS / _floor_steps_per_second(robot) / 3600
        for seeds in (int(s) for s in args.seeds.split(",")):
            repeats = []
            for repeat in range(args.repeats):
                done = subprocess.run([sys.executable, __file__, "--_point", agent, str(seeds),
                                       str(args.epochs_per_task), args.backend], capture_output=True,
                                      text=True, env=env, check=True)
                repeats.append(json.loads(done.stdout.strip().splitlines()[-1]))
                print(f"{agent} S={seeds} repeat {repeat + 1}: "
                      f"{repeats[-1]['seconds_per_epoch']['total']:.2f} s/epoch/seed", flush=True)
            totals = [r["seconds_per_epoch"]["total"] for r in repeats]
            row = {"agent": agent, "robot": robot, "seeds": seeds,
                   "compute_backend": repeats[0]["compute_backend"],
                   "seconds_per_epoch_per_seed": {k: statistics.median(r["seconds_per_epoch"][k] for r in repeats)
                                                  for k in repeats[0]["seconds_per_epoch"]},
                   "total_range": [min(totals), max(totals)],
                   "passes": statistics.median(r["passes"] for r in repeats),
                   "run_hours_per_seed": statistics.median(totals) * PAPER_EPOCHS / 3600,
                   "peak_mib_per_seed": statistics.median(r["peak_mib_per_seed"] for r in repeats),
                   "floor_run_hours": floor_hours}
            row["times_floor"] = row["run_hours_per_seed"] / floor_hours
            single = next((r for r in rows if r["agent"] == agent and r["seeds"] == 1), row)
            row["vs_single"] = row["run_hours_per_seed"] / single["run_hours_per_seed"]
            row["update_vs_single"] = (row["seconds_per_epoch_per_seed"]["update"]
                                       / single["seconds_per_epoch_per_seed"]["update"])
            rows.append(row)
            print(f"{row['agent']:>15} S={row['seeds']}: {row['run_hours_per_seed']:.3f} run-h/seed "
                  f"({row['vs_single']:.2f}x S=1, update {row['update_vs_single']:.2f}x, "
                  f"{row['times_floor']:.1f}x floor), {row['peak_mib_per_seed']:.0f} MiB/seed", flush=True)
            result["load_after"] = os.getloadavg()
            out.write_text(json.dumps(result, indent=1))  # after every point: a stopped run keeps its points
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
