"""Save and restore the complete state of one (wrapped) environment, for mid-episode checkpoints.

The trainer checkpoints in the middle of episodes and must resume bit for bit. Everything that
decides the future of an environment goes into one picklable dict of numpy arrays, ints, strings
and ``None``:

- the MuJoCo integration state (``mj_getState`` with ``mjSTATE_INTEGRATION``: time, qpos, qvel,
  actuator activations, the constraint solver's warm start, controls and applied forces);
- the active task (the model edits follow from it) and, as checks, robot and fault model;
- the environment's ``np_random`` bit-generator state (reset noise) and the action space's;
- each wrapper's counters: the ``TimeLimit`` step count, ``OrderEnforcing``'s reset flag, and
  the state of any wrapper with ``get_wrapper_state``/``set_wrapper_state`` methods.

``PassiveEnvChecker`` only inspects the first ``reset``/``step`` and never changes results, so a
restored environment is simply marked as checked. Wrappers this module does not know raise a
ValueError: a wrapper with hidden state (say, episode statistics) would silently break resumes.
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.wrappers import (
    ClipAction,
    OrderEnforcing,
    PassiveEnvChecker,
    RescaleAction,
    TimeLimit,
)

from safecl.envs.velocity import VelocityTaskMixin

STATE_FORMAT = "safecl.env_state/1"
_MJ_STATE = mujoco.mjtState.mjSTATE_INTEGRATION

# Wrappers whose behaviour depends on nothing but their constructor arguments.
_STATELESS_WRAPPERS: tuple[type, ...] = (ClipAction, RescaleAction)


def _base_env(env: gym.Env) -> VelocityTaskMixin:
    base = env.unwrapped
    if not isinstance(base, VelocityTaskMixin):
        raise TypeError(
            "expected a safecl environment (made by safecl.envs.make_env), "
            f"got {type(base).__name__}"
        )
    return base


def _wrapper_chain(env: gym.Env) -> list[gym.Wrapper]:
    chain = []
    while isinstance(env, gym.Wrapper):
        chain.append(env)
        env = env.env
    return chain


def _wrapper_state(wrapper: gym.Wrapper) -> dict[str, Any]:
    if hasattr(wrapper, "get_wrapper_state"):
        return dict(wrapper.get_wrapper_state())
    if isinstance(wrapper, TimeLimit):
        return {"elapsed_steps": wrapper._elapsed_steps}
    if isinstance(wrapper, OrderEnforcing):
        return {"has_reset": bool(wrapper._has_reset)}
    if isinstance(wrapper, PassiveEnvChecker):
        return {"checked_render": bool(wrapper.checked_render)}
    if isinstance(wrapper, _STATELESS_WRAPPERS):
        return {}
    raise ValueError(
        f"cannot save the state of wrapper {type(wrapper).__name__}; supported: TimeLimit, "
        "OrderEnforcing, PassiveEnvChecker, ClipAction, RescaleAction, the safecl wrappers, and "
        "wrappers with get_wrapper_state()/set_wrapper_state() methods"
    )


def _set_wrapper_state(wrapper: gym.Wrapper, state: dict[str, Any]) -> None:
    if hasattr(wrapper, "set_wrapper_state"):
        wrapper.set_wrapper_state(state)
    elif isinstance(wrapper, TimeLimit):
        wrapper._elapsed_steps = state["elapsed_steps"]
    elif isinstance(wrapper, OrderEnforcing):
        wrapper._has_reset = state["has_reset"]
    elif isinstance(wrapper, PassiveEnvChecker):
        wrapper.checked_reset = True
        wrapper.checked_step = True
        wrapper.checked_data_reuse = True
        wrapper._previous_data = None
        wrapper.checked_render = state["checked_render"]


def _rng_state(rng: np.random.Generator | None) -> dict[str, Any] | None:
    return None if rng is None else copy.deepcopy(rng.bit_generator.state)


def _make_rng(state: dict[str, Any] | None) -> np.random.Generator | None:
    if state is None:
        return None
    bit_generator = getattr(np.random, state["bit_generator"])()
    bit_generator.state = copy.deepcopy(state)
    return np.random.Generator(bit_generator)


def get_env_state(env: gym.Env) -> dict[str, Any]:
    """The complete, picklable state of ``env`` (a safecl environment, wrapped or not)."""
    base = _base_env(env)
    model, data = base.model, base.data
    mj_state = np.empty(mujoco.mj_stateSize(model, _MJ_STATE), dtype=np.float64)
    mujoco.mj_getState(model, data, mj_state, _MJ_STATE)
    chain = _wrapper_chain(env)
    return {
        "format": STATE_FORMAT,
        "robot": base.robot.name,
        "fault_model": base.fault_model,
        "task": base.task,
        "mj_state_spec": int(_MJ_STATE),
        "mj_state": mj_state,
        "np_random": _rng_state(base._np_random),
        "np_random_seed": getattr(base, "_np_random_seed", None),
        "action_space_rng": _rng_state(base.action_space._np_random),
        "wrappers": [
            {"class": type(w).__name__, "state": _wrapper_state(w)} for w in chain
        ],
    }


def set_env_state(env: gym.Env, state: dict[str, Any]) -> None:
    """Put ``env`` into ``state`` (from :func:`get_env_state`); its next steps replay exactly.

    ``env`` may have been made in any task; it must be the same robot and fault model, with the
    same wrappers, and must know the saved task (extra tasks included).
    """
    if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
        raise ValueError(f"not an environment state of format {STATE_FORMAT!r}")
    base = _base_env(env)
    for key, have in (("robot", base.robot.name), ("fault_model", base.fault_model)):
        if state[key] != have:
            raise ValueError(f"state is for {key} {state[key]!r}, the environment has {have!r}")
    chain = _wrapper_chain(env)
    names = [type(w).__name__ for w in chain]
    saved = [w["class"] for w in state["wrappers"]]
    if names != saved:
        raise ValueError(f"state was saved with wrappers {saved}, the environment has {names}")
    if state["mj_state_spec"] != int(_MJ_STATE):
        raise ValueError("state holds a different kind of MuJoCo state")

    base.set_task(state["task"])
    model, data = base.model, base.data
    mj_state = np.asarray(state["mj_state"], dtype=np.float64)
    if mj_state.shape != (mujoco.mj_stateSize(model, _MJ_STATE),):
        raise ValueError("state's MuJoCo state does not fit this model")
    mujoco.mj_setState(model, data, mj_state, _MJ_STATE)
    mujoco.mj_forward(model, data)  # derived quantities (positions, contacts) for render/inspection
    base._np_random = _make_rng(state["np_random"])
    base._np_random_seed = state["np_random_seed"]
    base.action_space._np_random = _make_rng(state["action_space_rng"])
    for wrapper, saved_wrapper in zip(chain, state["wrappers"]):
        _set_wrapper_state(wrapper, saved_wrapper["state"])
