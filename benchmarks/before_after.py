"""The fast path against the plain implementation on this machine: one results file per run.

Runs :func:`safecl.reporting.bench.run_bench` (what ``safecl bench`` runs) twice in one process, the
fast path first (its numbers matter most if the machine gets busy later):

- ``before``: the plain reference (``compute_backend="plain"``, ``processes=None``: autograd and
  ``torch.optim`` per minibatch, Gymnasium's ``SyncVectorEnv`` in this process, one core);
- ``after``: ``compute_backend="compiled"`` and ``processes`` = the cores this process may use.

and writes ``<out-dir>/<date>-<cores>core.json`` (``{"machine", "before", "after", "load"}``,
each of ``before``/``after`` as ``safecl bench --json`` writes it) and a short Markdown table next
to it. The plain update is slow (a first epoch runs 40 passes of ~3 ms minibatches, ~40 s), so
``--before-epochs`` can be smaller than ``--epochs``: the estimate extrapolates per pass anyway.
Every number records the load average around it: on a busy machine they are pessimistic.

Usage: ``python benchmarks/before_after.py [--robot halfcheetah,ant] [--algo safe-ewc,cpo]
[--epochs 20] [--before-epochs 5] [--repeat 3] [--skip-before] [--out-dir benchmarks/results]``.
A shared or virtualised machine's speed drifts by tens of percent within minutes; ``--repeat``
shows how much that moves the numbers.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
from pathlib import Path

from safecl.reporting.bench import TARGETS, format_table, machine_info, run_bench, write_json


def _targets_table(after: dict) -> str:
    lines = ["| robot | algo | 8M-step minutes (target) | measured ratio | run ratio (target) | "
             "Fisher s (< 1) | peak MB (< 1500) |", "|---|---|---|---|---|---|---|"]
    for robot, by_algo in after.items():
        target = TARGETS.get(robot, {"minutes": float("nan"), "ratio": float("nan")})
        for algo, r in by_algo.items():
            lines.append(
                f"| {robot} | {algo} | {r['est_8M_minutes']:.1f} ({target['minutes']}) | "
                f"{r['ratio_to_raw']:.1%} | {r['run_ratio_to_raw']:.1%} ({target['ratio']:.0%}) | "
                f"{r['fisher_s']:.3f} | {r['peak_rss_mb']:.0f} |")
    return "\n".join(lines)


def _median_run(runs: list[dict]) -> dict:
    """The run of median whole-run ratio to the raw rate (the lower middle one of an even count)."""
    return sorted(runs, key=lambda r: r["run_ratio_to_raw"])[(len(runs) - 1) // 2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="halfcheetah,ant")
    parser.add_argument("--algo", default="safe-ewc,cpo")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--before-epochs", type=int, default=None)
    parser.add_argument("--out-dir", default=str(Path(__file__).parent / "results"))
    parser.add_argument("--repeat", type=int, default=1,
                        help="benchmark the fast path this many times (interleaved); 'after' is "
                             "the run of median whole-run ratio, 'after_repeats' keeps them all")
    parser.add_argument("--skip-before", action="store_true",
                        help="only the fast path; the plain reference's section of an existing "
                             "results file of today is carried over")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    robots, algos = args.robot.split(","), args.algo.split(",")
    info = machine_info()
    cores = info["cores"]
    doc = {"machine": info, "load": {"start": os.getloadavg()}}
    repeats = [run_bench(robots, algos, args.epochs, "compiled", cores) for _ in range(args.repeat)]
    doc["after"] = {robot: {algo: _median_run([rep[robot][algo] for rep in repeats])
                            for algo in algos} for robot in robots}
    if args.repeat > 1:
        doc["after_repeats"] = {robot: {algo: [rep[robot][algo] for rep in repeats]
                                        for algo in algos} for robot in robots}
    doc["load"]["after_done"] = os.getloadavg()
    stem = f"{datetime.date.today().isoformat()}-{cores}core"
    out = Path(args.out_dir)
    target = out / f"{stem}.json"
    previous = json.loads(target.read_text()) if target.exists() else None
    if not args.skip_before:
        doc["before"] = run_bench(robots, algos, args.before_epochs or args.epochs, "plain", None)
        doc["load"]["before_done"] = os.getloadavg()
    elif previous and "before" in previous:
        doc["before"] = previous["before"]
        previous_load = previous.get("load", {})
        doc["load"]["before"] = previous_load.get("before", previous_load)
        doc["before_from"] = previous.get("made_at", "an earlier run of today")
    doc["made_at"] = datetime.datetime.now().isoformat(timespec="seconds")
    if previous is not None:  # kept beside the new file, never overwritten
        kept = target.with_name(f"{stem}.{previous.get('made_at', 'earlier').replace(':', '')}.json.old")
        target.replace(kept)
        print(f"the earlier results file is kept as {kept}")
    write_json(doc, target)
    parts = [f"# Benchmark {stem}: {info['cpu']}, {cores} cores, torch {info['torch']}, "
             f"mujoco {info['mujoco']}", ""]
    for name in ("before", "after"):
        if name in doc:
            parts += [f"## {name}", "", format_table(doc[name], markdown=True), ""]
    if "after_repeats" in doc:
        parts += [f"## after, all {args.repeat} repeats (run ratio, 8M-step minutes)", ""]
        for robot, by_algo in doc["after_repeats"].items():
            for algo, runs in by_algo.items():
                cells = ", ".join(f"{r['run_ratio_to_raw']:.1%} / {r['est_8M_minutes']:.1f} min"
                                  for r in runs)
                parts.append(f"- {robot} {algo}: {cells}")
        parts.append("")
    parts += ["## targets (after)", "", _targets_table(doc["after"]), "",
              f"Load averages (1, 5, 15 min): {json.dumps(doc['load'])}", ""]
    (out / f"{stem}.md").write_text("\n".join(parts))
    print("\n".join(parts))


if __name__ == "__main__":
    main()
