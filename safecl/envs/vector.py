"""Seeded vector environments whose sub-environments switch task together.

:func:`make_vec_env` builds a Gymnasium 1.x vector env with ``AutoresetMode.SAME_STEP``: a
finished episode's last observation is in ``info["final_obs"]`` (for bootstrapping at time-limit
truncation) and the returned observation already starts the next episode. Sub-environment ``i``
starts from seed ``seed + i`` on the first ``reset()``, with or without a seed argument
(:class:`~safecl.envs.wrappers.FirstResetSeed`); its action space is seeded the same way.

With SAME_STEP autoreset Gymnasium merges a reset sub-environment's *reset* info into ``info``
and moves the finished step's info to ``info["final_info"]``, so ``info["cost"]`` would miss the
cost of every episode's last step. The vector envs here fill step-only keys (``cost``,
``x_velocity``, the reward terms, ...) back in from ``final_info``: ``info["cost"]`` is always the
cost of the step just taken, shape ``(num_envs,)``, for every sub-environment. Keys the reset
provides (``x_position``, ...) describe the returned observation.

For speed, :class:`~safecl.envs.process_vector.ProcessVectorEnv` (``make_vec_env(...,
processes=k)``) steps the same environments in ``k`` processes at once, one block of
environments each, bit-identically, and reports only what the trainer reads (``cost`` and
``final_obs``).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv, VectorEnv

from safecl.envs.faults import TaskEdits
from safecl.envs.make import make_env
from safecl.envs.process_vector import ProcessVectorEnv
from safecl.envs.robots import (
    STUDY_ROBOTS,
    RobotSpec,
    check_fault_model,
    check_task,
    get_robot,
    register_robot,
)
from safecl.envs.wrappers import FirstResetSeed

_STATE_ATTR = "safecl_env_state"


def fill_step_info(info: dict[str, Any]) -> dict[str, Any]:
    """Fill keys the autoreset sub-environments lack from ``info["final_info"]``, in place."""
    final = info.get("final_info")
    if not final:
        return info
    for key, values in final.items():
        if key.startswith("_") or isinstance(values, dict) or f"_{key}" not in final:
            continue
        from_final = final[f"_{key}"]
        if key in info:
            mask = info[f"_{key}"]
            take = from_final & ~mask
            if take.any():
                merged = np.array(info[key], copy=True)
                merged[take] = values[take]
                info[key] = merged
                info[f"_{key}"] = mask | take
        else:
            info[key] = np.array(values, copy=True)
            info[f"_{key}"] = np.array(from_final, copy=True)
    return info


class SafeSyncVectorEnv(SyncVectorEnv):
    """``SyncVectorEnv`` whose step info always carries the step's ``cost`` for every env."""

    def step(self, actions):
        obs, rewards, terminations, truncations, info = super().step(actions)
        return obs, rewards, terminations, truncations, fill_step_info(info)


class SafeAsyncVectorEnv(AsyncVectorEnv):
    """``AsyncVectorEnv`` whose step info always carries the step's ``cost`` for every env."""

    def step(self, actions):
        obs, rewards, terminations, truncations, info = super().step(actions)
        return obs, rewards, terminations, truncations, fill_step_info(info)


def _make_sub_env(
    robot: str | RobotSpec,
    task: str,
    fault_model: str,
    seed: int,
    extra_tasks: Mapping[str, TaskEdits] | None,
    kwargs: dict[str, Any],
) -> gym.Env:
    if isinstance(robot, RobotSpec):  # a registered robot, in a worker that may not know it yet
        robot = register_robot(robot).name
    env = make_env(robot, task, fault_model=fault_model, extra_tasks=extra_tasks, **kwargs)
    env.action_space.seed(seed)
    return FirstResetSeed(env, seed)


def make_vec_env(
    robot: str,
    num_envs: int,
    seed: int,
    task: str = "nominal",
    asynchronous: bool = False,
    fault_model: str = "paper",
    *,
    extra_tasks: Mapping[str, TaskEdits] | None = None,
    processes: int | None = None,
    pin: bool = False,
    **kwargs: Any,
) -> VectorEnv:
    """``num_envs`` copies of ``robot`` in ``task``; sub-environment ``i`` is seeded ``seed + i``.

    ``asynchronous=True`` runs each sub-environment in its own process (``AsyncVectorEnv``);
    ``processes=k`` steps them in ``k`` processes, this one included, several each
    (:class:`ProcessVectorEnv`; one per core is the fastest; ``pin`` pins them to cores).
    Keyword arguments go to every sub-environment (see :func:`safecl.envs.make_env`).
    """
    spec = get_robot(robot)
    check_fault_model(spec, fault_model)
    check_task(spec, task, fault_model, extra_tasks)
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    seed = int(seed)
    extra = None if extra_tasks is None else dict(extra_tasks)
    # A robot beyond the study's travels as its spec, which a spawned worker registers.
    robot_arg = spec.name if spec in STUDY_ROBOTS else spec
    env_fns = [
        functools.partial(
            _make_sub_env, robot_arg, task, fault_model, seed + i, extra, dict(kwargs)
        )
        for i in range(num_envs)
    ]
    if processes is not None:
        if asynchronous:
            raise ValueError("choose asynchronous=True or processes=k, not both")
        vec_env: VectorEnv = ProcessVectorEnv(env_fns, processes, pin=pin)
    else:
        cls = SafeAsyncVectorEnv if asynchronous else SafeSyncVectorEnv
        vec_env = cls(env_fns, autoreset_mode=AutoresetMode.SAME_STEP)
    vec_env.action_space.seed(seed)
    return vec_env


def set_vec_task(vec_env: VectorEnv, name: str) -> None:
    """Switch every sub-environment of ``vec_env`` to task ``name`` at once (sync or async).

    The name is checked against the first sub-environment before any of them switches.
    """
    tasks = vec_env.get_attr("tasks")
    if name not in tasks[0]:
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(tasks[0])}")
    vec_env.call("set_task", name)


def get_vec_env_state(vec_env: VectorEnv) -> list[dict[str, Any]]:
    """The state of each sub-environment (:func:`safecl.envs.get_env_state`), in order."""
    _check_vec(vec_env)
    return list(vec_env.get_attr(_STATE_ATTR))


def set_vec_env_state(vec_env: VectorEnv, states: Sequence[dict[str, Any]]) -> None:
    """Restore each sub-environment from ``states`` (one per sub-environment, in order)."""
    _check_vec(vec_env)
    if len(states) != vec_env.num_envs:
        raise ValueError(f"got {len(states)} states for {vec_env.num_envs} environments")
    vec_env.set_attr(_STATE_ATTR, list(states))


def _check_vec(vec_env: VectorEnv) -> None:
    if not isinstance(vec_env, (SafeSyncVectorEnv, SafeAsyncVectorEnv, ProcessVectorEnv)):
        raise TypeError("expected a vector env made by safecl.envs.make_vec_env")
