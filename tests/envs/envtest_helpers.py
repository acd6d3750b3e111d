"""Helpers shared by the environment tests: model array snapshots, rollouts, contact counts.

Imported by name (pytest's default import mode puts this folder on ``sys.path``).
"""

from __future__ import annotations

import safecl  # noqa: F401  (chooses MUJOCO_GL before mujoco is first imported)

import mujoco
import numpy as np

from safecl.study import FAULT_MODELS as FAULT_MODEL_NAMES
from safecl.study import ROBOTS as ROBOT_NAMES
from safecl.study import TASKS as TASK_NAMES


def model_arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Copies of every numpy array attribute of ``model`` plus its ``stat`` values."""
    out = {}
    for name in dir(model):
        if name.startswith("_"):
            continue
        value = getattr(model, name, None)
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
    for name in ("meaninertia", "meanmass", "meansize", "extent", "center"):
        out[f"stat.{name}"] = np.array(getattr(model.stat, name), copy=True)
    return out


def differing_arrays(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> list[str]:
    """Names whose arrays are not bit-identical (NaN-aware, dtype-sensitive)."""
    assert a.keys() == b.keys()
    return sorted(
        k for k in a if a[k].dtype != b[k].dtype or a[k].tobytes() != b[k].tobytes()
    )


def rollout(env, actions: np.ndarray, seed: int | None = None) -> dict[str, np.ndarray]:
    """Reset (with ``seed``) then step ``actions``, resetting after episode ends."""
    obs, _ = env.reset(seed=seed)
    out = {"obs": [obs], "reward": [], "cost": [], "done": []}
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        out["obs"].append(obs)
        out["reward"].append(reward)
        out["cost"].append(info["cost"])
        out["done"].append(terminated or truncated)
        if terminated or truncated:
            obs, _ = env.reset()
            out["obs"].append(obs)
    return {k: np.asarray(v) for k, v in out.items()}


def random_actions(n: int, size: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, size)).astype(np.float32)


def floor_contacts(model: mujoco.MjModel, data: mujoco.MjData, geoms: set[int]) -> int:
    """Number of active contacts between the floor and any of ``geoms``."""
    floor = model.geom("floor").id
    count = 0
    for i in range(data.ncon):
        c = data.contact[i]
        pair = {int(c.geom1), int(c.geom2)}
        if floor in pair and pair & geoms:
            count += 1
    return count


def any_contacts(data: mujoco.MjData, geoms: set[int]) -> int:
    """Number of active contacts that involve any of ``geoms`` (with anything)."""
    return sum(
        1
        for i in range(data.ncon)
        if {int(data.contact[i].geom1), int(data.contact[i].geom2)} & geoms
    )
