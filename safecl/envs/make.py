"""``make_env`` and the registration of the safecl environment ids with Gymnasium."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
from gymnasium.envs.registration import load_env_creator

from safecl.envs.faults import TaskEdits
from safecl.envs.robots import ROBOT_SPECS, check_fault_model, check_task, get_robot


def register_envs() -> None:
    """Register the environment id of every robot in the registry with Gymnasium (idempotent).

    A robot whose ``entry_point`` class serves another robot (a class of
    :mod:`safecl.envs.velocity` shared by robots on one model) is registered with
    ``robot=<its name>`` among the id's keyword arguments; a class's own robot without.
    """
    for spec in ROBOT_SPECS.values():
        if spec.env_id not in gymnasium.registry:
            own = getattr(load_env_creator(spec.entry_point), "robot", None)
            gymnasium.register(
                id=spec.env_id,
                entry_point=spec.entry_point,
                max_episode_steps=spec.max_episode_steps,
                kwargs={} if own == spec else {"robot": spec.name},
            )


def make_env(
    robot: str,
    task: str = "nominal",
    render_mode: str | None = None,
    fault_model: str = "paper",
    *,
    extra_tasks: Mapping[str, TaskEdits] | None = None,
    **kwargs: Any,
) -> gymnasium.Env:
    """One environment of ``robot`` (a name of :data:`~safecl.envs.robots.ROBOT_SPECS`:
    ``"halfcheetah"``, ``"ant"`` or one registered since) in ``task``.

    Made with ``gymnasium.make`` on the registered id, so the standard wrappers apply
    (passive checker, order enforcing, the 1000-step ``TimeLimit``). ``extra_tasks`` adds named
    tasks (tuples of :class:`ModelEdit`) to the fault model's table; other keyword arguments go
    to the Gymnasium environment (``reset_noise_scale``, ``width``, ``max_episode_steps``, ...).
    Unknown robots, tasks and fault models raise ValueError before MuJoCo is touched.
    """
    spec = get_robot(robot)
    check_fault_model(spec, fault_model)
    check_task(spec, task, fault_model, extra_tasks)
    register_envs()
    if extra_tasks is not None:
        kwargs["extra_tasks"] = dict(extra_tasks)
    return gymnasium.make(
        spec.env_id, task=task, fault_model=fault_model, render_mode=render_mode, **kwargs
    )
