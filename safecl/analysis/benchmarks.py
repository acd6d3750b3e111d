"""What the Performance chapter reads from ``benchmarks/results/``: the paper-scale benchmark
(``safecl bench``, ``benchmarks/before_after.py``), the speed levers (``benchmarks/levers.py``),
the grid layouts (``benchmarks/grid_layout.py``), the cost of a video frame
(``benchmarks/video_frames.py``) and seeds batched in one process
(``benchmarks/seed_batch_training.py``), as tables and captions."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from safecl.algorithms import uses_trust_region
from safecl.paths import project_root

BENCHMARK_VERSIONS = {"before": "plain", "after": "fast"}
"""The two sides of a results file: ``before`` the plain reference on one core
(``compute_backend="plain"``, ``processes=None``), ``after`` the compiled fast path on every core."""


def _newest(pattern: str, folder: str | Path | None) -> Path | None:
    """The last file matching ``pattern`` in ``folder`` (default ``benchmarks/results/``) in name
    order (names start with the date), or ``None``."""
    folder = Path(folder) if folder is not None else project_root() / "benchmarks" / "results"
    files = sorted(folder.glob(pattern))
    return files[-1] if files else None


def latest_benchmark(folder: str | Path | None = None) -> Path | None:
    """The newest ``<date>-<k>core.json`` results file in ``folder`` (default
    ``benchmarks/results/``), or ``None`` when there is none."""
    return _newest("*-*core.json", folder)


def load_benchmark(path: str | Path) -> dict:
    """A results file of ``benchmarks/before_after.py``: machine, load, ``before`` and ``after``."""
    import json

    doc = json.loads(Path(path).read_text())
    if "after" not in doc:
        raise ValueError(f"{path} is not a before/after benchmark file (no 'after' section)")
    return doc


def benchmark_summary(doc: dict) -> pd.DataFrame:
    """One row per run (robot and algorithm) and side: the raw and training rates (steps/s), the ratio of
    the measured epochs and of the estimated whole run to the raw rate, the estimated 8M-step run
    in minutes, the Fisher's seconds and the peak memory (MB), with the targets beside the fast
    path's rows and whether it met all of them."""
    from safecl.reporting.bench import FISHER_TARGET_S, MEMORY_TARGET_MB, TARGETS

    rows = []
    for side in ("before", "after"):
        for robot, by_algo in doc.get(side, {}).items():
            for algo, r in by_algo.items():
                target = TARGETS.get(robot, {})
                rows.append({
                    "run": f"{robot} {algo}",
                    "version": f"{BENCHMARK_VERSIONS[side]}, {r['cores']} core"
                               + ("s" if r["cores"] > 1 else ""),
                    "raw/s": round(r["raw_steps_per_s"]),
                    "train/s": round(r["train_steps_per_s"]),
                    "ratio": round(r["ratio_to_raw"], 3),
                    "run ratio": round(r["run_ratio_to_raw"], 3),
                    "target ratio": target.get("ratio") if side == "after" else None,
                    "8M min": round(r["est_8M_minutes"], 1),
                    "target min": target.get("minutes") if side == "after" else None,
                    "Fisher s": round(r["fisher_s"], 3),
                    "peak MB": round(r["peak_rss_mb"]),
                    "met": (r["est_8M_minutes"] <= target["minutes"]
                            and r["run_ratio_to_raw"] >= target["ratio"]
                            and r["fisher_s"] < FISHER_TARGET_S
                            and r["peak_rss_mb"] < MEMORY_TARGET_MB)
                    if side == "after" and target else None,
                })
    return pd.DataFrame(rows).set_index(["run", "version"])


def pass_counts(doc: dict) -> dict[str, tuple[float, float]]:
    """The range over the file's PPO-based runs (both sides) of the mean PPO passes per epoch:
    ``"measured"`` in the benchmark's first epochs, ``"run"`` over a whole run (the authors'
    logged ``Train/StopIter``), which the estimates use; empty when the file holds neither."""
    rows = [r for side in ("before", "after") for by_algo in doc.get(side, {}).values()
            for algo, r in by_algo.items() if not uses_trust_region(algo)
            and all(isinstance(r.get(k), (int, float)) and math.isfinite(r[k])
                    for k in ("passes_mean_measured", "passes_mean_run"))]
    if not rows:
        return {}
    measured = [r["passes_mean_measured"] for r in rows]
    run = [r["passes_mean_run"] for r in rows]
    return {"measured": (min(measured), max(measured)), "run": (min(run), max(run))}


def benchmark_breakdown(doc: dict) -> pd.DataFrame:
    """Seconds of the estimated run's mean epoch by phase, one row per robot, algorithm and side
    (``breakdown_s_per_epoch``; physics, inference, buffer, update, Fisher, evaluation, logging)."""
    rows = []
    for side in ("before", "after"):
        for robot, by_algo in doc.get(side, {}).items():
            for algo, r in by_algo.items():
                if "breakdown_s_per_epoch" in r:
                    rows.append({"run": f"{robot} {algo}: {BENCHMARK_VERSIONS[side]}",
                                 **r["breakdown_s_per_epoch"]})
    return pd.DataFrame(rows).set_index("run") if rows else pd.DataFrame()


def benchmark_spread(doc: dict) -> pd.DataFrame:
    """Lowest, median and highest whole-run ratio and 8M-step minutes over the fast path's
    repeated benchmarks (``after_repeats``, from ``before_after.py --repeat``); empty without."""
    rows = []
    for robot, by_algo in doc.get("after_repeats", {}).items():
        for algo, runs in by_algo.items():
            ratios = np.array([r["run_ratio_to_raw"] for r in runs])
            minutes = np.array([r["est_8M_minutes"] for r in runs])
            rows.append({("run", ""): f"{robot} {algo}", ("repeats", ""): len(runs),
                         ("run ratio", "lowest"): round(ratios.min(), 3),
                         ("run ratio", "median"): round(float(np.median(ratios)), 3),
                         ("run ratio", "highest"): round(ratios.max(), 3),
                         ("8M min", "lowest"): round(minutes.min(), 1),
                         ("8M min", "median"): round(float(np.median(minutes)), 1),
                         ("8M min", "highest"): round(minutes.max(), 1)})
    if not rows:
        return pd.DataFrame()
    table = pd.DataFrame(rows)
    table.columns = pd.MultiIndex.from_tuples(table.columns)
    return table.set_index(("run", "")).rename_axis("run")


def benchmark_caption(doc: dict, path: str | Path) -> str:
    """Where and how the benchmark was made, for the figure and table captions."""
    machine = doc["machine"]
    epochs = {side: sorted({r["epochs"] for by in doc.get(side, {}).values() for r in by.values()})
              for side in ("before", "after")}
    parts = [f"`{Path(path).name}`: {machine['cpu']}, {machine['cores']} cores, "
             f"torch {machine['torch']}, MuJoCo {machine['mujoco']}",
             "paper hyperparameters (20,000 steps an epoch, 400 epochs an 8M-step run)",
             f"fast path: {', '.join(map(str, epochs['after']))} epochs measured"]
    if epochs["before"]:
        parts.append(f"plain reference: {', '.join(map(str, epochs['before']))} epochs measured")
    return "; ".join(parts)


def latest_levers(folder: str | Path | None = None) -> Path | None:
    """The newest ``<date>-<k>core-levers.json`` of ``benchmarks/levers.py``, or ``None``."""
    return _newest("*-*core-levers.json", folder)


def levers_table(path: str | Path) -> tuple[pd.DataFrame, str]:
    """The speed settings added one at a time (rows in order) and a caption saying on what."""
    import json

    doc = json.loads(Path(path).read_text())
    rows = []
    for label, r in doc["settings"].items():
        rows.append({
            "settings": label, "cores": r["cores"],
            "update s/pass": round(r["update_s_per_pass"], 3),
            "rollout steps/s": round(r["rollout_steps_per_s"]),
            "raw steps/s": round(r["raw_steps_per_s"]),
            "whole-run ratio to raw": round(r["run_ratio_to_raw"], 3),
            "8M-step run (min, est.)": round(r["est_8M_minutes"], 1),
        })
    machine = doc["machine"]
    caption = (f"`{Path(path).name}`: {doc['robot']} {doc['algo']}, {doc['epochs']} epochs of "
               f"20,000 steps per setting, {machine['cpu']}, {machine['cores']} cores")
    return pd.DataFrame(rows).set_index("settings"), caption


def latest_grid_layout(folder: str | Path | None = None, late: bool = False) -> Path | None:
    """The newest ``benchmarks/results/*core-grid-layout.json`` (``benchmarks/grid_layout.py``);
    ``late``: of runs resumed part-way (``*core-grid-layout-late.json``, ``--from``)."""
    return _newest("*core-grid-layout-late.json" if late else "*core-grid-layout.json", folder)


def grid_layout_table(path: str | Path) -> tuple[pd.DataFrame, str]:
    """Seconds per epoch of each measured run in the two grid layouts, the study steps per second
    they give, and a caption with the study's estimated wall time in each."""
    doc = json.loads(Path(path).read_text())
    per_epoch = doc["seconds_per_epoch"]
    cores = doc.get("cores", 2)
    rows = []
    for run in per_epoch["parallel"]:
        par, single = per_epoch["parallel"][run], per_epoch["single"].get(run, math.nan)
        rows.append({"run": run,
                     f"{cores} at once, 1 process: s/epoch": round(par, 2),
                     f"1 at once, {cores} processes: s/epoch": round(single, 2),
                     "study steps/s, 2 at once": round(cores * 20_000 / par),
                     "study steps/s, 1 at once": round(20_000 / single)})
    hours = doc.get("study_hours", {})
    caption = (f"{cores} cores, {doc['made_at']}; steady state over {doc.get('window_s', 0):.0f} s "
               f"after {doc.get('warmup', 0)} warm-up epochs")
    if "from" in doc:
        caption += (" of copies of runs resumed part-way ("
                    + ", ".join(f"{name.split('#')[0]} {Path(src['run']).name} from its checkpoint "
                                f"at epoch {src['epoch']}" for name, src in doc["from"].items()) + ")")
    if all(math.isfinite(hours.get(k, math.nan)) for k in ("parallel", "single")):
        caption += (f". The whole paper study (36 runs) from scratch at these rates: "
                    f"{hours['parallel']:.1f} h with {cores} runs at once, {hours['single']:.1f} h "
                    "with one run at a time")
    return pd.DataFrame(rows).set_index("run"), caption + f" (`{Path(path).name}`)"


def latest_video_frames(folder: str | Path | None = None) -> Path | None:
    """The newest ``<date>-<k>core-video-frames.json`` of ``benchmarks/video_frames.py``, or ``None``."""
    return _newest("*-*core-video-frames.json", folder)


def video_frames_table(path: str | Path) -> tuple[pd.DataFrame, str]:
    """Milliseconds per video frame with MuJoCo's shadow map and with the videos' smaller one,
    per robot and frame size, with the frames' mean difference; and a caption."""
    doc = json.loads(Path(path).read_text())
    default, ours = doc["default_map"], doc["video_map"]
    rows = [{"robot": r["robot"], "frame": f"{r['width']} x {r['height']}",
             f"ms/frame, {default} map": round(r["ms_default_map"], 1),
             f"ms/frame, {ours} map": round(r["ms_video_map"], 1),
             "ratio": round(r["ms_video_map"] / r["ms_default_map"], 2),
             "mean difference (grey levels)": round(r["mean_grey_difference"], 2)} for r in doc["rows"]]
    machine = doc["machine"]
    caption = (f"`{Path(path).name}`: median of {doc['frames']} frames per setting, {machine['cpu']}, "
               f"{machine['cores']} cores, made {doc['made_at']}")
    return pd.DataFrame(rows).set_index(["robot", "frame"]), caption


def latest_seed_batch(folder: str | Path | None = None) -> Path | None:
    """The newest ``<date>-<k>core-seed-batch.json`` of ``benchmarks/seed_batch_training.py``, or ``None``."""
    return _newest("*-*core-seed-batch.json", folder)


SEED_BATCH_AGENTS = {"hc-ppo": "HalfCheetah PPO", "hc-working-ewc": "HalfCheetah PPO+EWC, working EWC",
                     "ant-ppo": "Ant PPO"}
"""The agents of ``benchmarks/seed_batch_training.py``, as the chapter names them."""
SEED_BATCH_ALGOS = {"hc-ppo": "ppo", "hc-working-ewc": "ppo-ewc", "ant-ppo": "ppo"}
"""Their algorithms, whose colours the figure draws them in."""


def seed_batch_table(path: str | Path) -> tuple[pd.DataFrame, str]:
    """Per agent and batch size S: run-hours per seed of a 400-epoch run (median, and the range
    over repeats), its phases in seconds per epoch, its ratio to S = 1 and to the single-core
    floor, and memory per seed; and a caption with the machine and its load."""
    from safecl.sigfig import sig

    doc = json.loads(Path(path).read_text())
    rows = []
    for r in doc["rows"]:
        phases = r["seconds_per_epoch_per_seed"]
        low, high = (x * 400 / 3600 for x in r["total_range"])
        rows.append({"agent": SEED_BATCH_AGENTS.get(r["agent"], r["agent"]), "seeds a process": r["seeds"],
                     "run-hours per seed": f"{sig(r['run_hours_per_seed'])} ({sig(low)} to {sig(high)})",
                     "env s/epoch": sig(phases["env"]), "inference s/epoch": sig(phases["inference"]),
                     "update s/epoch": sig(phases["update"]), "passes": sig(r.get("passes", float("nan"))),
                     "time vs 1 a process": sig(r["vs_single"]), "update vs 1 a process": sig(r["update_vs_single"]),
                     "times the floor": sig(r["times_floor"]), "MiB per seed": sig(r["peak_mib_per_seed"])})
    machine = doc["machine"]
    caption = (f"`{Path(path).name}`: median of {doc['repeats']} repeats, {doc['epochs_per_task']} epochs "
               f"a task (the second task's timed), {machine.get('cpu', '?')}, {machine.get('cores', '?')} cores, "
               f"load average {doc['load_before'][0]:.1f} before and {doc['load_after'][0]:.1f} after")
    return pd.DataFrame(rows).set_index(["agent", "seeds a process"]), caption


SEED_BATCH_AIMS = (
    ("The update's time per seed, against one run per process", "update_vs_single", None, 0.4),
    ("A HalfCheetah working PPO+EWC run's time per seed, against one run per process", "vs_single",
     "hc-working-ewc", 0.55),
    ("HalfCheetah PPO's time per seed, in times the single-core floor", "times_floor", "hc-ppo", 2.5),
    ("Ant PPO's time per seed, against one run per process", "vs_single", "ant-ppo", 1.0),
)
"""The aims the seed batch was built to, set before it was built: (what, the results file's
field, the agent it holds for or None for every agent, the most it may be at the largest S)."""


def _agent_ends(rows: list[dict]) -> dict[str, tuple[dict, dict]]:
    """Per agent of a results file's rows, in their order: its rows at the smallest and the largest S."""
    ends: dict[str, tuple[dict, dict]] = {}
    for r in rows:
        low, high = ends.get(r["agent"], (r, r))
        ends[r["agent"]] = (r if r["seeds"] < low["seeds"] else low, r if r["seeds"] > high["seeds"] else high)
    return ends


def seed_batch_aims(path: str | Path) -> list[str]:
    """Per aim of :data:`SEED_BATCH_AIMS`, one sentence: its bound, each agent's value at its
    largest S in the results file, and whether every one of them meets the bound (aims whose
    agent the file lacks are left out)."""
    from safecl.sigfig import sig

    ends = _agent_ends(json.loads(Path(path).read_text())["rows"])
    out = []
    for what, field_name, agent, bound in SEED_BATCH_AIMS:
        measured = [top for a, (_, top) in ends.items() if agent in (None, a) and top["seeds"] > 1]
        if not measured:
            continue
        values = ", ".join(f"{SEED_BATCH_AGENTS.get(r['agent'], r['agent'])} {sig(r[field_name])} at "
                           f"S = {r['seeds']}" for r in measured)
        met = all(r[field_name] <= bound for r in measured)
        out.append(f"{what}: at most {bound:g}; measured {values}: {'met' if met else 'not met'}.")
    return out


def seed_batch_verdicts(path: str | Path) -> list[str]:
    """Per agent of a ``seed_batch_training`` results file, one sentence: at its largest S, the
    time per seed and the update's time per seed against one run per process, memory per seed
    against S = 1, and the times the floor at S = 1 and at that S."""
    from safecl.sigfig import sig

    rows = json.loads(Path(path).read_text())["rows"]
    out = []
    for agent, (one, top) in _agent_ends(rows).items():
        if one["seeds"] != 1 or top["seeds"] == 1:
            continue
        out.append(f"{SEED_BATCH_AGENTS.get(agent, agent)}: at S = {top['seeds']} a seed takes "
                   f"{sig(top['vs_single'])} of its time alone and its update {sig(top['update_vs_single'])} of "
                   f"the update's; memory per seed {sig(one['peak_mib_per_seed'])} to {sig(top['peak_mib_per_seed'])} MiB; "
                   f"{sig(one['times_floor'])} times the floor alone, {sig(top['times_floor'])} at S = {top['seeds']}.")
    for robot in dict.fromkeys(r["robot"] for r in rows):
        floors = sorted({r["floor_run_hours"] for r in rows if r["robot"] == robot})
        if floors and floors[-1] > 1.1 * floors[0]:
            out.append(f"The {robot} floor, measured before each agent's points, moved from {sig(floors[0])} to "
                       f"{sig(floors[-1])} run-hours within the run: the machine's speed drifted, so the ratios "
                       "to S = 1, each agent's points side by side, are the comparison to read.")
    return out

