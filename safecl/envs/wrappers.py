"""Small wrappers: the Safety-Gymnasium 6-tuple adapter and the first-reset seed of vector envs."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from safecl.envs.state import get_env_state, set_env_state


class SafetyGymnasiumAdapter(gym.Wrapper):
    """Return Safety-Gymnasium's ``(obs, reward, cost, terminated, truncated, info)`` from step.

    The cost is the wrapped environment's ``info["cost"]`` (it stays in ``info`` as well), so
    code written against Safety-Gymnasium's API runs unchanged. ``reset`` is untouched.
    """

    def step(self, action: Any) -> tuple[Any, float, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, float(info["cost"]), terminated, truncated, info

    def get_wrapper_state(self) -> dict[str, Any]:
        """The adapter has no state of its own (for :func:`safecl.envs.get_env_state`)."""
        return {}

    def set_wrapper_state(self, state: dict[str, Any]) -> None:
        """Nothing to restore."""


def as_safety_gymnasium(env: gym.Env) -> SafetyGymnasiumAdapter:
    """Wrap ``env`` so that ``step`` returns the 6-tuple of Safety-Gymnasium, cost third."""
    return SafetyGymnasiumAdapter(env)


class FirstResetSeed(gym.Wrapper):
    """Seed the first ``reset`` with ``seed`` when the caller gives none.

    Vector environments reset their sub-environments without seeds unless told otherwise; this
    wrapper makes sub-environment ``i`` of :func:`safecl.envs.make_vec_env` start from seed
    ``seed + i`` whether or not the first ``reset`` passes a seed, so the easy call is the
    reproducible one. An explicit seed always wins; later resets continue the seeded generator.

    The ``safecl_env_state`` property gives and takes the whole environment state
    (:func:`safecl.envs.get_env_state`), so ``vec_env.get_attr``/``set_attr`` can checkpoint
    sub-environments of synchronous and asynchronous vector envs alike.
    """

    def __init__(self, env: gym.Env, seed: int) -> None:
        super().__init__(env)
        self._pending_seed: int | None = int(seed)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is None:
            seed = self._pending_seed
        self._pending_seed = None
        return self.env.reset(seed=seed, options=options)

    def get_wrapper_state(self) -> dict[str, Any]:
        """The wrapper's own state (whether the first-reset seed is still pending)."""
        return {"pending_seed": self._pending_seed}

    def set_wrapper_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`get_wrapper_state` returned."""
        self._pending_seed = state["pending_seed"]

    @property
    def safecl_env_state(self) -> dict[str, Any]:
        """The full state of this environment and its wrappers (see ``get_env_state``)."""
        return get_env_state(self)

    @safecl_env_state.setter
    def safecl_env_state(self, state: dict[str, Any]) -> None:
        set_env_state(self, state)
