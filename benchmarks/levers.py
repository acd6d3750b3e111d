"""Which speed lever gives what: one robot and algorithm, the speed settings added one at a time.

Runs :func:`safecl.reporting.bench.bench_one` (what ``safecl bench`` runs) for each of

1. ``plain``: the reference, one process (autograd and ``torch.optim`` per minibatch);
2. ``fast``: flat parameters, hand-written gradients, the fused numpy forward while collecting;
3. ``compiled``: the fast path's minibatch steps through ``torch.compile``, four per call;
4. ``compiled, processes=<cores>``: the envs stepped by one process per core and the critics'
   minibatch steps in a second process beside the actor's,

in that order, in one process run, and writes ``<out-dir>/<date>-<cores>core-levers.json`` and
a Markdown table beside it (an existing file of the same name is kept as ``*.json.old``).

Usage: ``python benchmarks/levers.py [--robot ant] [--algo safe-ewc] [--epochs 6]``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
from pathlib import Path

from safecl.reporting.bench import bench_config, bench_one, format_rows, machine_info

COLUMNS = (
    ("raw_steps_per_s", "raw steps/s", "{:.0f}"),
    ("rollout_steps_per_s", "rollout steps/s", "{:.0f}"),
    ("update_s_per_pass", "update s/pass", "{:.3f}"),
    ("update_s_per_epoch", "update s/epoch (measured)", "{:.2f}"),
    ("train_steps_per_s", "train steps/s", "{:.0f}"),
    ("run_ratio_to_raw", "whole-run ratio to raw", "{:.1%}"),
    ("est_8M_minutes", "8M-step run (min)", "{:.1f}"),
    ("peak_rss_mb", "peak MB", "{:.0f}"),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="ant")
    parser.add_argument("--algo", default="safe-ewc")
    parser.add_argument("--epochs", type=int, default=6, help="training epochs per setting")
    parser.add_argument("--out-dir", default=str(Path(__file__).parent / "results"))
    args = parser.parse_args()
    info = machine_info()
    cores = info["cores"]
    settings = [("plain", None, None), ("fast", "fast", None), ("compiled", "compiled", None),
                (f"compiled, processes={cores}", "compiled", cores)]
    doc: dict = {"machine": info, "robot": args.robot, "algo": args.algo, "epochs": args.epochs,
                 "made_at": datetime.datetime.now().isoformat(timespec="seconds"), "settings": {}}
    for label, backend, processes in settings:
        print(f"levers: {args.robot} {args.algo}, {label} ...", flush=True)
        cfg = bench_config(args.robot, args.algo, backend, processes)
        doc["settings"][label] = bench_one(cfg, args.epochs)
    doc["load_end"] = os.getloadavg()

    out = Path(args.out_dir)
    stem = f"{datetime.date.today().isoformat()}-{cores}core-levers"
    target = out / f"{stem}.json"
    if target.exists():
        kept = target.with_name(f"{stem}.{datetime.datetime.now():%H%M%S}.json.old")
        target.replace(kept)
        print(f"the earlier results file is kept as {kept}")
    out.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(doc, indent=2) + "\n")
    text = "\n".join([
        f"# Speed levers, {args.robot} {args.algo}: {info['cpu']}, {cores} cores, "
        f"torch {info['torch']}, mujoco {info['mujoco']}", "",
        f"Paper hyperparameters, {args.epochs} epochs of 20,000 steps per setting (the first "
        "excluded from the rates), the settings added one at a time. Raw: the simulator alone "
        "on as many processes as the setting steps environments with.", "",
        format_rows(("settings",), [((label,), r) for label, r in doc["settings"].items()],
                    COLUMNS, markdown=True), ""])
    (out / f"{stem}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
