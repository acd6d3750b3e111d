"""Vector environments stepped by several processes at once, bit-identically: :class:`ProcessVectorEnv`.

``make_vec_env(..., processes=k)`` (:mod:`safecl.envs.vector`) builds one: the environments are
split into ``k`` contiguous blocks, this process steps the first and one worker process each of
the others, through shared memory.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from safecl._processes import helper_process_setup, join_or_terminate


_STEP, _DONE = b"s", b"k"
"""The one-byte messages of a step: the hot path sends no pickles."""

SPIN_SECONDS = 0.002
"""How long a process polls for the other side's step message before it blocks on the pipe.

Waking a process blocked on a pipe is slow on a busy or virtualised machine, beside stepping a
few environments; within a rollout the other side answers well inside this budget, so the wait
is a poll loop, and only a long pause (the update) ends in a blocking read.
"""


def _wait(conn: Any) -> bytes:
    """The next message on ``conn``: poll (yielding the core) for ``SPIN_SECONDS``, then block."""
    end = time.perf_counter() + SPIN_SECONDS
    while not conn.poll(0) and time.perf_counter() < end:
        os.sched_yield()
    return conn.recv_bytes()


def _shared_views(buffers: dict[str, Any], shapes: dict[str, tuple[int, ...]],
                  dtypes: dict[str, Any]) -> dict[str, np.ndarray]:
    return {k: np.frombuffer(buffers[k], dtype=dtypes[k]).reshape(shapes[k]) for k in buffers}


def _step_block(envs: Sequence[gym.Env], first: int, arrays: dict[str, np.ndarray]) -> None:
    """Step sub-environments ``first, first + 1, ...`` on their actions, SAME_STEP autoreset."""
    act, obs, final_obs = arrays["actions"], arrays["obs"], arrays["final_obs"]
    reward, cost = arrays["reward"], arrays["cost"]
    terminated, truncated = arrays["terminated"], arrays["truncated"]
    for j, env in enumerate(envs):
        i = first + j
        o, r, term, trunc, info = env.step(act[i])
        reward[i], cost[i], terminated[i], truncated[i] = r, info["cost"], term, trunc
        if term or trunc:  # SAME_STEP autoreset, as SyncVectorEnv does it
            final_obs[i] = o
            o, _ = env.reset()
        obs[i] = o


def _block_command(envs: Sequence[gym.Env], first: int, arrays: dict[str, np.ndarray],
                   command: str, args: tuple) -> Any:
    """The rare commands (reset, attributes, method calls) on one block of sub-environments."""
    if command == "reset":
        seeds, options = args
        for j, (env, seed) in enumerate(zip(envs, seeds)):
            arrays["obs"][first + j], _ = env.reset(seed=seed, options=options)
        return None
    if command == "get_attr":
        return [env.get_wrapper_attr(args[0]) for env in envs]
    if command == "set_attr":
        name, values = args
        for env, value in zip(envs, values):
            env.set_wrapper_attr(name, value)
        return None
    if command == "call":
        name, call_args, call_kwargs = args
        out = []
        for env in envs:
            function = env.get_wrapper_attr(name)
            out.append(function(*call_args, **call_kwargs) if callable(function) else function)
        return out
    if command == "close":
        for env in envs:
            env.close()
        return None
    raise ValueError(f"unknown command {command!r}")


def _worker_main(conn: Any, env_fns: Sequence[Callable[[], gym.Env]], first: int,
                 buffers: dict[str, Any], shapes: dict[str, tuple[int, ...]],
                 dtypes: dict[str, Any], core: int | None) -> None:
    """A worker process of :class:`ProcessVectorEnv`: steps one block of sub-environments."""
    helper_process_setup()
    if core is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {core})
    try:
        envs = [fn() for fn in env_fns]
        arrays = _shared_views(buffers, shapes, dtypes)
        conn.send(("ok", None))
    except Exception:  # noqa: BLE001 - reported to the parent, which raises
        conn.send(("error", traceback.format_exc()))
        return
    try:
        while True:
            message = _wait(conn)
            try:
                if message == _STEP:
                    _step_block(envs, first, arrays)
                    conn.send_bytes(_DONE)
                    continue
                command, args = pickle.loads(message)
                conn.send(("ok", _block_command(envs, first, arrays, command, args)))
                if command == "close":
                    return
            except Exception:  # noqa: BLE001 - reported to the parent, which raises
                conn.send(("error", traceback.format_exc()))
    except (EOFError, ConnectionError):  # the owner exited without closing (or was killed first)
        return


class ProcessVectorEnv(VectorEnv):
    """Sub-environments stepped by ``processes`` processes at once, this one included.

    ``AsyncVectorEnv`` runs one process per environment and pickles every step's results and
    infos through a pipe; with 10 environments on 2 cores that is 10 processes fighting for the
    cores and a pipe round trip per environment. Here the environments are split into
    ``processes`` contiguous blocks: this process steps the first block itself while one worker
    process per other block steps its own, writing observations, rewards, flags and costs straight
    into shared memory; a step costs one byte each way per worker, and the waits poll rather than
    sleep (:data:`SPIN_SECONDS`). With one process per core nobody waits for a core. The policy
    runs batched in this process on all observations at once, between steps.

    The same environment code runs on the same actions, so the results are bit-identical to
    :class:`SafeSyncVectorEnv`'s. The step info carries what the trainer reads, not everything
    the environments report: ``info["cost"]`` (the cost of the step just taken, for every
    environment) and, where an episode ended, ``info["final_obs"]`` (``info["_final_obs"]`` marks
    those rows). ``reset`` returns an empty info. Actions reach the environments as float64 (what
    the trainer passes; a float32 action would reach a ``SyncVectorEnv``'s environments as
    float32). ``pin=True`` pins process ``w`` (this one is 0) to core ``w mod cores`` until
    :meth:`close`.
    """

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], processes: int, pin: bool = False,
                 context: str = "spawn") -> None:
        n = len(env_fns)
        if not 1 <= processes <= n:
            raise ValueError(f"processes must be in 1..{n}, got {processes}")
        self.num_envs = n
        self.closed = False
        self._conns: list[Any] = []
        self._procs: list[Any] = []
        blocks = np.array_split(np.arange(n), processes)
        self._first = [int(b[0]) for b in blocks]
        self._sizes = [len(b) for b in blocks]
        self._envs: list[gym.Env] = []
        self._affinity: set[int] | None = None
        """This process's cores before pinning, restored by close()."""
        try:
            self._start(multiprocessing.get_context(context), env_fns, blocks, pin)
        except BaseException:
            self.close()
            raise

    def _start(self, ctx: Any, env_fns: Sequence[Callable[[], gym.Env]],
               blocks: Sequence[np.ndarray], pin: bool) -> None:
        self._envs = [env_fns[i]() for i in blocks[0]]
        obs_space, act_space = self._envs[0].observation_space, self._envs[0].action_space
        for space in (obs_space, act_space):
            if not isinstance(space, gym.spaces.Box):
                raise TypeError(f"ProcessVectorEnv needs Box spaces, got {space}")
        if obs_space.dtype != np.float64:
            raise TypeError(f"ProcessVectorEnv needs float64 observations, got {obs_space.dtype}")
        n = self.num_envs
        shapes = {"actions": (n, *act_space.shape), "obs": (n, *obs_space.shape),
                  "final_obs": (n, *obs_space.shape), "reward": (n,), "cost": (n,),
                  "terminated": (n,), "truncated": (n,)}
        dtypes = {k: (np.bool_ if k in ("terminated", "truncated") else np.float64) for k in shapes}
        buffers = {k: ctx.RawArray("b" if dtypes[k] is np.bool_ else "d", int(np.prod(shapes[k])))
                   for k in shapes}
        self._arrays = _shared_views(buffers, shapes, dtypes)
        cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else [0]
        if pin and hasattr(os, "sched_setaffinity"):
            self._affinity = set(cores)
            os.sched_setaffinity(0, {cores[0]})
        for w, block in enumerate(blocks[1:], start=1):
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_worker_main, name=f"safecl-env-worker-{w}", daemon=True,
                args=(child, [env_fns[i] for i in block], int(block[0]), buffers, shapes, dtypes,
                      cores[w % len(cores)] if pin else None))
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)
        for conn in self._conns:
            self._reply(conn)
        self.single_observation_space, self.single_action_space = obs_space, act_space
        self.observation_space = batch_space(obs_space, n)
        self.action_space = batch_space(act_space, n)
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def _reply(self, conn: Any) -> Any:
        try:
            status, value = pickle.loads(_wait(conn))
        except EOFError as exc:
            raise RuntimeError(
                "an environment worker process died (workers are spawned: a script that builds "
                "the environments must guard its entry point with `if __name__ == '__main__':`)"
            ) from exc
        if status == "error":
            raise RuntimeError(f"an environment worker failed:\n{value}")
        return value

    def _command(self, command: str, per_block_args: Sequence[tuple]) -> list[Any]:
        """Run ``command`` on every block; every worker's reply is read before anything raises,
        so that a failure leaves the pipes in step."""
        for conn, args in zip(self._conns, per_block_args[1:]):
            conn.send_bytes(pickle.dumps((command, args)))
        results: list[Any] = []
        errors: list[BaseException] = []
        try:
            results.append(_block_command(self._envs, 0, self._arrays, command, per_block_args[0]))
        except Exception as exc:  # noqa: BLE001 - raised below, once the workers have answered
            errors.append(exc)
        for conn in self._conns:
            try:
                results.append(self._reply(conn))
            except RuntimeError as exc:
                errors.append(exc)
        if errors:
            raise errors[0]
        return results

    def _split(self, values: Sequence[Any]) -> list[list[Any]]:
        return [list(values[f : f + k]) for f, k in zip(self._first, self._sizes)]

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-environment; ``seed`` as in ``SyncVectorEnv`` (int i -> i, i+1, ...)."""
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"got {len(seeds)} seeds for {self.num_envs} environments")
        self._command("reset", [(s, options) for s in self._split(seeds)])
        return self._arrays["obs"].copy(), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                 dict[str, Any]]:
        arrays = self._arrays
        arrays["actions"][...] = actions
        for conn in self._conns:
            conn.send_bytes(_STEP)
        _step_block(self._envs, 0, arrays)
        for conn in self._conns:
            message = _wait(conn)
            if message != _DONE:
                raise RuntimeError(f"an environment worker failed:\n{pickle.loads(message)[1]}")
        terminated, truncated = arrays["terminated"].copy(), arrays["truncated"].copy()
        done = terminated | truncated
        info: dict[str, Any] = {"cost": arrays["cost"].copy(), "_cost": np.ones(self.num_envs, bool)}
        if done.any():
            info["final_obs"] = arrays["final_obs"].copy()
            info["_final_obs"] = done
        return arrays["obs"].copy(), arrays["reward"].copy(), terminated, truncated, info

    def get_attr(self, name: str) -> tuple[Any, ...]:
        return tuple(v for part in self._command("get_attr", [(name,)] * len(self._first))
                     for v in part)

    def set_attr(self, name: str, values: Any) -> None:
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"got {len(values)} values for {self.num_envs} environments")
        self._command("set_attr", [(name, part) for part in self._split(values)])

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        per_block = [(name, args, kwargs)] * len(self._first)
        return tuple(v for part in self._command("call", per_block) for v in part)

    def worker_pids(self) -> list[int]:
        """Process ids of the worker processes (to measure their memory, say)."""
        return [p.pid for p in self._procs]

    def close(self, **kwargs: Any) -> None:
        if self.closed:
            return
        self.closed = True
        for env in self._envs:
            env.close()
        for conn, proc in zip(self._conns, self._procs):
            try:
                if proc.is_alive():
                    conn.send_bytes(pickle.dumps(("close", ())))
                    if conn.poll(10):
                        conn.recv_bytes()
            except Exception:  # noqa: BLE001 - a broken worker is terminated below
                pass
            join_or_terminate(proc)
            conn.close()
        if self._affinity is not None:
            os.sched_setaffinity(0, self._affinity)
