"""The seed-batched update against today's single-seed fast update: minibatch-step time per seed.

For each backend (``fast``: eager, ``compiled``: ``torch.compile``) and each number of seeds S, it
times the PPO update's minibatch passes of S agents that differ only in seed, run as one
:class:`safecl.fast.seeds.SeedBatch` (one call per minibatch step for all S), and, as the
baseline, one agent's :meth:`FastPPO.minibatch_passes <safecl.fast.ppo.FastPPO.minibatch_passes>`
(S such agents cost S times as much, one after another). Reported per backend and S: seconds per
minibatch step per seed,

    t_repeat / (S x passes x minibatches per pass),

median and range over the repeats, the first call (compilation, warm-up) excluded, and the
median's ratio to the baseline's. The sizes are the robot's (observation and action dimensions),
the paper's networks and minibatch (64-64, 64 rows); the passes all run (no KL stop), on a batch
of ``--rows`` random rows (a multiple of 4 x 64 keeps the compiled path to one graph). One thread
(``torch.set_num_threads(1)``), as a training run computes. The update's passes only: no
environment steps, no Fisher. Numbers on a loaded machine are indicative.

Usage: ``python benchmarks/seed_batch.py [--seeds 1,2,4,8] [--backends fast,compiled]
[--robot halfcheetah] [--rows 4096] [--passes 2] [--repeats 5] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import torch

from safecl.agents import UpdateProgress, make_agent
from safecl.agents.buffer import RolloutBatch
from safecl.config import TrainConfig, profile_config
from safecl.envs import make_env
from safecl.fast.base import subnormals_flushed
from safecl.fast.seeds import SeedBatch
from safecl.reporting.bench import machine_info

PROGRESS = UpdateProgress(0, 400)


def robot_dims(cfg: TrainConfig) -> tuple[int, int]:
    """The robot's observation and action dimensions, read from its environment."""
    env = make_env(cfg.robot, task=cfg.tasks[0], fault_model=cfg.fault_model, **cfg.env_kwargs())
    try:
        return env.observation_space.shape[0], env.action_space.shape[0]
    finally:
        env.close()


def random_batch(agent, obs_dim: int, rows: int, seed: int) -> RolloutBatch:
    """A batch of random observations with the agent's own actions and log-probabilities."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(rows, obs_dim, generator=g)
    act, logp, _, _ = agent.model.step(obs, g)
    adv_r, adv_c, ret_r, ret_c = (torch.randn(rows, generator=g) for _ in range(4))
    return RolloutBatch(obs, act, logp, adv_r, adv_c, ret_r, ret_c, mean_episode_cost=0.0)


def step_flops(obs_dim: int, act_dim: int, hidden: tuple[int, ...], minibatch: int, rows: int) -> int:
    """Floating-point operations of the matrix products of one PPO minibatch step, per seed.

    Per network of layer sizes n_0 .. n_L on B rows (a multiply-add counted as 2): the forward
    2 B sum_l n_{l-1} n_l, the weight gradients as much again, the input gradients of layers 2..L
    2 B sum_{l>=2} n_{l-1} n_l; for the actor (output A) and both critics (output 1). Plus the
    pass's KL forward of the actor over all ``rows``, shared out over the pass's minibatches
    (ceil(rows / B) of them). Elementwise work (tanh, Adam, the surrogate) is not counted: the
    rate this gives is what the step achieves on its matrix products, a lower bound of the
    core's matrix rate it would need.
    """
    def products(sizes: list[int]) -> int:
        return sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))

    def per_network(sizes: list[int]) -> int:  # forward and weight gradients, then input gradients
        return 2 * minibatch * (2 * products(sizes) + products(sizes[1:]))

    actor, critic = [obs_dim, *hidden, act_dim], [obs_dim, *hidden, 1]
    kl_forward = 2 * rows * products(actor) / -(-rows // minibatch)
    return int(per_network(actor) + 2 * per_network(critic) + kl_forward)


def matmul_rate(size: int = 1024, repeats: int = 5) -> float:
    """The core's matrix rate in GFLOP/s: a one-thread float32 ``size`` x ``size`` product, best of ``repeats``."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    a @ b
    best = min(time_repeats(lambda: a @ b, repeats))
    return 2 * size**3 / best / 1e9


def time_repeats(run, repeats: int) -> list[float]:
    """Seconds of each of ``repeats`` calls of ``run``, after one untimed call (warm-up, compilation)."""
    run()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return times


def summary(times: list[float], steps_per_seed: int, seeds: int) -> dict:
    """Median, min and max seconds per minibatch step per seed."""
    per = [t / (steps_per_seed * seeds) for t in times]
    return {"median_s": statistics.median(per), "min_s": min(per), "max_s": max(per)}


def bench_backend(cfg: TrainConfig, dims: tuple[int, int], seed_counts: list[int], rows: int,
                  repeats: int) -> dict:
    """The baseline and every S of one backend: ``{"single": summary, "batched": {S: summary}}``."""
    obs_dim, act_dim = dims
    steps_per_seed = cfg.update_iters * -(-rows // cfg.minibatch_size)
    single = make_agent(cfg, obs_dim, act_dim)
    batch = random_batch(single, obs_dim, rows, 0)

    def run_single() -> None:
        with subnormals_flushed():
            single.minibatch_passes(batch, batch.adv_r, PROGRESS)

    out = {"single": summary(time_repeats(run_single, repeats), steps_per_seed, 1), "batched": {}}
    for seeds in seed_counts:
        agents = [make_agent(cfg.replace(seed=s), obs_dim, act_dim) for s in range(seeds)]
        batches = [random_batch(agent, obs_dim, rows, s) for s, agent in enumerate(agents)]
        seed_batch = SeedBatch(agents)

        def run_batched() -> None:
            seed_batch.minibatch_passes(batches, [b.adv_r for b in batches], PROGRESS)

        out["batched"][seeds] = summary(time_repeats(run_batched, repeats), steps_per_seed, seeds)
        print(f"  {cfg.compute_backend}, S = {seeds}: done", flush=True)
    return out


def format_table(results: dict, flops: int) -> str:
    """A Markdown table: backend, S, ms per step per seed (median [min, max]), ratio to the
    baseline, and the matrix products' rate at the median (``flops`` per step, :func:`step_flops`)."""
    lines = ["| backend | seeds | ms per minibatch step per seed: median [min, max] | vs single-seed "
             "| matrix products, GFLOP/s |", "|---|---|---|---|---|"]

    def row(backend: str, label: str, s: dict, base: float) -> str:
        return (f"| {backend} | {label} | {1e3 * s['median_s']:.3f} [{1e3 * s['min_s']:.3f}, "
                f"{1e3 * s['max_s']:.3f}] | {s['median_s'] / base:.2f}x | {flops / s['median_s'] / 1e9:.1f} |")

    for backend, r in results.items():
        base = r["single"]["median_s"]
        lines.append(row(backend, "single-seed FastPPO", r["single"], base))
        lines += [row(backend, f"S = {seeds}", s, base) for seeds, s in r["batched"].items()]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1,2,4,8", help="comma list of seed counts S")
    parser.add_argument("--backends", default="fast,compiled", help="comma list: fast, compiled")
    parser.add_argument("--robot", default="halfcheetah")
    parser.add_argument("--algo", default="ppo", help="a PPO-family algorithm with a fast variant")
    parser.add_argument("--rows", type=int, default=4096, help="rows of each seed's batch")
    parser.add_argument("--passes", type=int, default=2, help="passes over the batch per update")
    parser.add_argument("--repeats", type=int, default=5, help="timed updates per setting")
    parser.add_argument("--json", help="also write the results to this JSON file")
    args = parser.parse_args()
    torch.set_num_threads(1)
    seed_counts = [int(s) for s in args.seeds.split(",")]
    base_cfg = profile_config("paper", robot=args.robot, algo=args.algo, update_iters=args.passes,
                              target_kl=1e9)  # every pass runs
    dims = robot_dims(base_cfg)
    load_start = os.getloadavg()
    results = {}
    for backend in args.backends.split(","):
        print(f"seed batch: {args.robot} {args.algo}, {backend} ...", flush=True)
        results[backend] = bench_backend(base_cfg.replace(compute_backend=backend), dims, seed_counts,
                                         args.rows, args.repeats)
    print(f"\n{args.robot} (obs {dims[0]}, act {dims[1]}), {args.algo}, 64-64, minibatch 64, "
          f"{args.rows} rows x {args.passes} passes, {args.repeats} repeats, one thread; load "
          f"average {load_start[0]:.1f} at the start, {os.getloadavg()[0]:.1f} at the end\n")
    flops = step_flops(*dims, tuple(base_cfg.hidden_sizes), base_cfg.minibatch_size, args.rows)
    rate = matmul_rate()
    print(format_table(results, flops))
    print(f"\n{flops / 1e6:.2f} MFLOP of matrix products per minibatch step per seed; the core's one-thread "
          f"1024 x 1024 float32 product runs at {rate:.1f} GFLOP/s")
    if args.json:
        doc = {"machine": machine_info(), "robot": args.robot, "algo": args.algo, "dims": dims,
               "rows": args.rows, "passes": args.passes, "repeats": args.repeats,
               "flops_per_step": flops, "matmul_gflops": rate,
               "load_start": load_start, "load_end": os.getloadavg(), "results": results}
        Path(args.json).write_text(json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    main()
