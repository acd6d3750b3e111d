"""``safecl bench``: training throughput measured against the physics limit, in one process run.

For each robot and algorithm the benchmark measures, on the same cores:

1. the raw simulator rate: ``processes`` processes at once (as many as the training steps
   environments with), each stepping one environment of the full ``make_env`` stack with random
   actions and resets, nothing else (:func:`raw_env_rate`), before and after the training (the
   two averaged: a shared machine's speed drifts);
2. a training run of the given config for ``epochs`` epochs through :func:`safecl.training.train.train`,
   exactly as ``safecl train`` runs it (its first epochs, checkpoints included), timing every
   epoch and sampling the memory of the run's processes;
3. one EWC Fisher of a full epoch's samples and one evaluation of the trained policy, which a
   paper run does at the end of each of its 8 task visits but its first epochs do not.

From these it reports the rollout rate, the update's seconds per epoch and per pass, the
end-to-end rate of the measured epochs (the first excluded: it pays compilation and warm-up) and
its ratio to the raw rate, the peak memory, and an estimate of a whole 8M-step run:

    startup + warm-up + 400 x (rollout + per-epoch overhead) + passes x (seconds per pass)
    + 8 x (Fisher + evaluation),

where ``passes`` is the number of PPO passes a whole run makes. ``breakdown_s_per_epoch`` splits
the estimate's mean epoch into physics (the envs' step calls), inference (policy, normaliser and
per-step bookkeeping), buffer (GAE and the batch), update, Fisher and evaluation (a run's 8 of
each spread over its 400 epochs) and logging (progress rows and checkpoints). The KL early stop makes the first
epochs more expensive than the rest (they run more of the 40 passes), so the estimate takes the
mean passes per epoch of the authors' published runs of the same algorithm and robot
(:data:`PUBLISHED_MEAN_PASSES`) rather than extrapolating the first epochs' count. CPO takes one trust-region step per epoch; its
update time is extrapolated per epoch.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import platform
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Sequence

import numpy as np

from safecl._processes import join_or_terminate
from safecl.algorithms import uses_trust_region
from safecl.config import TrainConfig, profile_config
from safecl.reporting.memory import MemorySampler

PUBLISHED_MEAN_PASSES = {
    ("halfcheetah", "safe-ewc"): 8.48,
    ("halfcheetah", "ppo-ewc"): 9.21,
    ("ant", "safe-ewc"): 8.37,
    ("ant", "ppo-ewc"): 9.46,
}
"""Mean ``Train/StopIter`` over all 400 epochs of the authors' 5 published runs (spec §6)."""
DEFAULT_MEAN_PASSES = 9.0
"""For PPO-based algorithms without published logs (PPO, PPO-Lagrangian): about PPO+EWC's."""

TARGETS = MappingProxyType({
    "halfcheetah": MappingProxyType({"minutes": 20.0, "ratio": 0.25}),
    "ant": MappingProxyType({"minutes": 45.0, "ratio": 0.60}),
})
"""The performance targets on a 2-core machine: minutes of one 8M-step run and the end-to-end
training rate as a fraction of the raw simulator rate on the same cores. Also: the Fisher of an
epoch under :data:`FISHER_TARGET_S` seconds and a run's memory under :data:`MEMORY_TARGET_MB`."""
FISHER_TARGET_S = 1.0
MEMORY_TARGET_MB = 1500.0


# --- the raw simulator rate -----------------------------------------------------------------------


def random_actions(env: Any, steps: int, seed: int) -> np.ndarray:
    """``steps`` actions drawn uniformly from [-1, 1], the raw rate's input, drawn before timing."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(steps, *env.action_space.shape))


def step_through(env: Any, actions: np.ndarray) -> float:
    """Step ``env`` on ``actions``, resetting at episode ends; the wall seconds it took."""
    t0 = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return time.perf_counter() - t0


def _raw_worker(robot: str, fault_model: str, steps: int, seed: int, start: Any, out: Any) -> None:
    from safecl.envs import make_env

    env = make_env(robot, fault_model=fault_model)
    actions = random_actions(env, steps, seed)
    env.reset(seed=seed)
    step_through(env, actions[: min(steps, 500)])  # warm-up
    start.wait()
    out.put(step_through(env, actions))
    env.close()


def raw_env_rate(robot: str, processes: int = 1, steps: int = 20_000,
                 fault_model: str = "paper") -> float:
    """Environment steps per second of ``processes`` processes stepping at the same time.

    Each process steps one environment (``make_env``, the trainer's stack: TimeLimit, the
    checker wrappers and the safecl cost) ``steps`` times with uniform random float64 actions
    in [-1, 1], resetting at episode ends; the rate is the total steps over the slowest
    process's time.
    """
    ctx = multiprocessing.get_context("spawn")
    start, out = ctx.Event(), ctx.Queue()
    procs = [ctx.Process(target=_raw_worker, args=(robot, fault_model, steps, i, start, out))
             for i in range(processes)]
    for p in procs:
        p.start()
    try:
        time.sleep(0.5)  # the workers build their environments
        start.set()
        times = [out.get(timeout=600) for _ in procs]
    finally:
        for p in procs:
            join_or_terminate(p, timeout=10)
    return processes * steps / max(times)


# --- one benchmark ----------------------------------------------------------------------------


def bench_config(robot: str, algo: str, backend: str, processes: int | None,
                 profile: str = "paper", **overrides: Any) -> TrainConfig:
    """The profile's config (paper hyperparameters) with the chosen speed settings."""
    return profile_config(profile, robot=robot, algo=algo, compute_backend=backend,
                          processes=processes, **overrides)


def _time_fisher_and_eval(cfg: TrainConfig, run_dir: Path) -> tuple[float, float]:
    """Seconds of one EWC Fisher (a full epoch of samples) and of one evaluation, for the
    trained agent in ``run_dir``'s checkpoint."""
    import torch

    from safecl.agents import make_agent
    from safecl.agents.buffer import RolloutBatch
    from safecl.agents.normalization import RunningMeanStd
    from safecl.envs import make_env
    from safecl.runfolder import RunFolder, tensors_to_arrays
    from safecl.training.train_eval import evaluate

    eval_env = make_env(cfg.robot, task=cfg.tasks[0], fault_model=cfg.fault_model,
                        **cfg.env_kwargs())
    obs_dim = eval_env.observation_space.shape[0]
    act_dim = eval_env.action_space.shape[0]
    agent = make_agent(cfg.replace(processes=None), obs_dim, act_dim)  # no helper process
    state = RunFolder(run_dir).checkpoint().state
    agent.model.load_state_dict(state["agent"]["model"])
    normalizer = RunningMeanStd((obs_dim,))
    normalizer.load_state_dict(tensors_to_arrays(state["normalizer"]))
    t_fisher = 0.0
    if agent.ewc is not None:  # the Fisher's cost does not depend on the values of the samples
        n = cfg.steps_per_epoch
        g = torch.Generator().manual_seed(0)
        obs = torch.randn(n, obs_dim, generator=g)
        act, logp, _, _ = agent.model.step(obs, g)
        zeros = torch.zeros(n)
        batch = RolloutBatch(obs, act, logp, zeros, zeros, zeros, zeros, 0.0, cost=zeros)
        t0 = time.perf_counter()
        agent.on_task_end(cfg.tasks[0], batch)
        t_fisher = time.perf_counter() - t0
    t0 = time.perf_counter()
    evaluate(cfg, eval_env, agent, normalizer, epoch=0)
    t_eval = time.perf_counter() - t0
    eval_env.close()
    return t_fisher, t_eval


@dataclass
class _TimedRun:
    """The timed training's progress rows, epoch-end clocks, clock around it, Fisher and
    evaluation seconds, and memory sampler (read at the end: it includes the Fisher's peak)."""

    rows: list[dict[str, Any]]
    stamps: list[float]
    t_start: float
    t_end: float
    t_fisher: float
    t_eval: float
    memory: MemorySampler


def _timed_run(cfg: TrainConfig, epochs: int, workdir: str | Path | None) -> _TimedRun:
    """Train ``cfg`` for ``epochs`` epochs in a temporary run folder, exactly as ``safecl train``
    does, stamping every epoch's end and sampling the memory; then time one Fisher and one
    evaluation of the trained agent. The run folder is removed afterwards."""
    from safecl.training.train import train

    tmp = Path(tempfile.mkdtemp(prefix="safecl-bench-", dir=workdir))
    rows: list[dict[str, Any]] = []
    stamps: list[float] = []

    def on_epoch(row: dict[str, Any]) -> None:
        stamps.append(time.perf_counter())
        rows.append(row)

    try:
        with MemorySampler() as memory:
            t_start = time.perf_counter()
            train(cfg, tmp / "run", progress_bar=False, stop_after_epochs=epochs, on_epoch=on_epoch)
            t_end = time.perf_counter()
        t_fisher, t_eval = _time_fisher_and_eval(cfg, tmp / "run")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return _TimedRun(rows, stamps, t_start, t_end, t_fisher, t_eval, memory)


def _update_extrapolation(cfg: TrainConfig, update: np.ndarray, passes: np.ndarray,
                          measured: slice) -> tuple[float, float, float, float]:
    """Seconds per pass, a whole run's mean passes and update seconds, the first epoch's warm-up.
    PPO is extrapolated per pass at the published mean passes (first epochs run more passes than
    a run's mean); CPO, one trust-region step an epoch, per epoch (its per-pass figures NaN)."""
    if not uses_trust_region(cfg.algo):
        per_pass = float(update[measured].sum() / passes[measured].sum())
        mean_passes = PUBLISHED_MEAN_PASSES.get((cfg.robot, cfg.algo), DEFAULT_MEAN_PASSES)
        update_run = per_pass * mean_passes * cfg.total_epochs
        warmup = float(update[0] - per_pass * passes[0])
    else:
        per_pass = mean_passes = math.nan
        update_run = float(np.mean(update[measured])) * cfg.total_epochs
        warmup = float(update[0] - np.mean(update[measured]))
    return per_pass, mean_passes, update_run, warmup


def _estimate(cfg: TrainConfig, run: _TimedRun) -> tuple[float, float, dict[str, Any]]:
    """The measured training rate (steps per second of the epochs after the first), the estimated
    seconds of a whole run, and the per-epoch figures the estimate is made of."""
    col = lambda key: np.array([float(r[key]) for r in run.rows])  # noqa: E731
    rollout, update = col("Time/Rollout"), col("Time/Update")
    passes = col("Train/StopIter")
    walls = np.diff([run.t_start, *run.stamps])
    measured = slice(1, None) if len(run.rows) > 1 else slice(None)  # epoch 1 warms up
    per_epoch_other = float(np.mean((walls - rollout - update)[measured]))
    per_pass, mean_passes, update_run, warmup = _update_extrapolation(cfg, update, passes, measured)
    startup = float(walls[0] - rollout[0] - update[0] - per_epoch_other)
    visits = len(cfg.tasks)
    rollout_s = float(np.mean(rollout[measured]))
    env_s = float(np.mean(col("Time/Env")[measured]))
    inference_s = float(np.mean(col("Time/Inference")[measured]))
    breakdown = {  # the estimated run's mean epoch, phase by phase
        "physics": env_s,
        "inference": inference_s,
        "buffer": rollout_s - env_s - inference_s,
        "update": (update_run + max(warmup, 0.0)) / cfg.total_epochs,
        "fisher": visits * run.t_fisher / cfg.total_epochs,
        "evaluation": visits * run.t_eval / cfg.total_epochs,
        "logging": per_epoch_other,
    }
    est_s = startup + cfg.total_epochs * sum(breakdown.values())
    steps_measured = cfg.steps_per_epoch * len(run.rows[measured])
    train_rate = steps_measured / float(walls[measured].sum())
    figures = {
        "rollout_steps_per_s": cfg.steps_per_epoch / rollout_s,
        "rollout_s_per_epoch": rollout_s,
        "env_s_per_epoch": env_s,
        "inference_s_per_epoch": inference_s,
        "breakdown_s_per_epoch": breakdown,
        "update_s_per_epoch": float(np.mean(update[measured])),
        "update_s_per_pass": per_pass,
        "passes_mean_measured": float(np.mean(passes)),
        "passes_mean_run": mean_passes,
        "other_s_per_epoch": per_epoch_other,
        "fisher_s": run.t_fisher,
        "eval_s": run.t_eval,
        "startup_s": startup,
        "warmup_s": warmup,
    }
    return train_rate, est_s, figures


def bench_one(cfg: TrainConfig, epochs: int, raw_steps: int = 20_000,
              workdir: str | Path | None = None) -> dict[str, Any]:
    """Benchmark one config: raw rate, ``epochs`` training epochs, Fisher, evaluation, estimate."""
    import torch

    processes = cfg.processes or 1
    load_before = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    raw_before = raw_env_rate(cfg.robot, processes, raw_steps, cfg.fault_model)
    run = _timed_run(cfg, epochs, workdir)
    # The speed of a shared or virtualised machine drifts by tens of percent within minutes:
    # the raw rate is measured before and after the training and the two averaged.
    raw_after = raw_env_rate(cfg.robot, processes, raw_steps, cfg.fault_model)
    raw = (raw_before + raw_after) / 2
    threads = torch.get_num_threads()
    load_after = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3

    train_rate, est_s, figures = _estimate(cfg, run)
    run_rate = cfg.total_steps / est_s
    return {
        "raw_steps_per_s": raw,
        "raw_steps_per_s_before": raw_before,
        "raw_steps_per_s_after": raw_after,
        "train_steps_per_s": train_rate,
        "ratio_to_raw": train_rate / raw,
        "est_8M_minutes": est_s / 60 * (8_000_000 / cfg.total_steps),
        "peak_rss_mb": run.memory.peak_rss_mb,
        "peak_pss_mb": run.memory.peak_pss_mb,
        "run_steps_per_s": run_rate,
        "run_ratio_to_raw": run_rate / raw,
        **figures,
        "epochs": len(run.rows),
        "total_s": run.t_end - run.t_start,
        "steps_per_epoch": cfg.steps_per_epoch,
        "compute_backend": cfg.compute_backend,
        "processes": cfg.processes,
        "cores": processes,
        "torch_threads": threads,
        "load_avg_before": list(load_before),
        "load_avg_after": list(load_after),
    }


def machine_info() -> dict[str, Any]:
    import mujoco
    import torch

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": model, "cores": cores, "python": platform.python_version(),
            "torch": torch.__version__, "mujoco": mujoco.__version__}


def run_bench(robots: Sequence[str], algos: Sequence[str], epochs: int, backend: str,
              processes: int | None, profile: str = "paper", raw_steps: int = 20_000,
              **overrides: Any) -> dict[str, dict[str, dict[str, Any]]]:
    """``{robot: {algo: {...}}}`` of :func:`bench_one` for every robot and algorithm."""
    results: dict[str, dict[str, dict[str, Any]]] = {}
    for robot in robots:
        for algo in algos:
            cfg = bench_config(robot, algo, backend, processes, profile, **overrides)
            results.setdefault(robot, {})[algo] = bench_one(cfg, epochs, raw_steps)
    return results


COLUMNS = (
    ("raw_steps_per_s", "raw/s", "{:.0f}"),
    ("rollout_steps_per_s", "rollout/s", "{:.0f}"),
    ("update_s_per_epoch", "update s/ep", "{:.2f}"),
    ("update_s_per_pass", "s/pass", "{:.3f}"),
    ("fisher_s", "Fisher s", "{:.2f}"),
    ("train_steps_per_s", "train/s", "{:.0f}"),
    ("ratio_to_raw", "ratio", "{:.1%}"),
    ("run_ratio_to_raw", "run ratio", "{:.1%}"),
    ("est_8M_minutes", "8M min", "{:.1f}"),
    ("peak_rss_mb", "peak MB", "{:.0f}"),
)


def format_table(results: dict[str, dict[str, dict[str, Any]]], markdown: bool = False) -> str:
    """The results as an aligned text table (or a Markdown one)."""
    rows = [((robot, algo), r) for robot, by_algo in results.items() for algo, r in by_algo.items()]
    return format_rows(("robot", "algo"), rows, COLUMNS, markdown)


def format_rows(label_names: Sequence[str], rows: Sequence[tuple[Sequence[str], dict[str, Any]]],
                columns: Sequence[tuple[str, str, str]], markdown: bool = False) -> str:
    """Rows of benchmark results as an aligned text table (or a Markdown one).

    Each row is (its labels, one per ``label_names``, a result dict); ``columns`` are
    ``(key, header, format)``; a missing, ``None`` or NaN value prints as ``-``.
    """
    header = [*label_names, *(name for _, name, _ in columns)]
    lines = []
    for labels, r in rows:
        cells = list(labels)
        for key, _, fmt in columns:
            value = r.get(key, math.nan)
            cells.append("-" if value is None or (isinstance(value, float) and math.isnan(value))
                         else fmt.format(value))
        lines.append(cells)
    if markdown:
        out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        out += ["| " + " | ".join(cells) + " |" for cells in lines]
        return "\n".join(out)
    widths = [max(len(str(c)) for c in col) for col in zip(header, *lines)]
    fmt_row = lambda cells: "  ".join(str(c).rjust(w) for c, w in zip(cells, widths))  # noqa: E731
    return "\n".join([fmt_row(header), *(fmt_row(cells) for cells in lines)])


def write_json(results: dict[str, Any], path: str | Path) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(results, indent=2) + "\n")
