"""Evaluation during training: the deterministic policy's return, cost and length on every task.

When due (every ``eval_every`` epochs, or at the end of each task visit when it is 0), the loop
runs ``eval_episodes`` episodes of each task of the sequence in a separate single env, acting with
the mean of the agent's acting policy on observations normalised by the training normaliser (not
updated). Each episode's reset seed comes from the run's seed, the epoch, the task's position and
the episode's index alone, so an evaluation does not consume training randomness and a resumed run
evaluates exactly as an uninterrupted one. Every row carries the ``Eval/<task>/...`` columns, NaN
in epochs without evaluation, so the log keeps one header.

(:mod:`safecl.acting.evaluate` evaluates a saved policy snapshot after training; this module the live
agent inside the loop.)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from safecl import columns as C
from safecl.agents.base import Agent
from safecl.agents.normalization import RunningMeanStd
from safecl.config import TrainConfig
from safecl.training.rollout import scale_action


def evaluation_seed(seed: int, epoch: int, task_index: int, episode: int) -> int:
    """Seed of one evaluation episode: independent of training randomness, so resumable."""
    return int(np.random.SeedSequence([seed, epoch, task_index, episode, 7]).generate_state(1)[0])


def evaluate(cfg: TrainConfig, eval_env: Any, agent: Agent, normalizer: RunningMeanStd,
             epoch: int) -> dict[str, float]:
    """Deterministic-policy return, cost and length on every task, in a separate eval env.

    The action is the mean of the agent's acting policy.
    """
    space = eval_env.action_space
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    policy = agent.acting_policy()
    logs: dict[str, float] = {}
    for task_index, task in enumerate(dict.fromkeys(cfg.tasks)):
        eval_env.unwrapped.set_task(task)
        rets, costs, lens = [], [], []
        for ep in range(cfg.eval_episodes):
            obs, _ = eval_env.reset(seed=evaluation_seed(cfg.seed, epoch, task_index, ep))
            total_r = total_c = 0.0
            length = 0
            done = False
            while not done:
                act = policy.mean_action(normalizer.normalize(obs[None], cfg.obs_clip))
                env_act = scale_action(act[0], low, high)
                obs, reward, terminated, truncated, info = eval_env.step(env_act)
                total_r += float(reward)
                total_c += float(info["cost"])
                length += 1
                done = terminated or truncated
            rets.append(total_r)
            costs.append(total_c)
            lens.append(length)
        logs[C.eval_return_column(task)] = float(np.mean(rets))
        logs[C.eval_cost_column(task)] = float(np.mean(costs))
        logs[C.eval_length_column(task)] = float(np.mean(lens))
    return logs


def eval_columns(cfg: TrainConfig) -> dict[str, float]:
    """The evaluation columns of a row, all NaN: what an epoch without evaluation logs."""
    return {C.eval_column(task, quantity): float("nan")
            for task in dict.fromkeys(cfg.tasks) for quantity in C.EVAL_QUANTITIES}
