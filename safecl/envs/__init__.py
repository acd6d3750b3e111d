"""The study's environments: HalfCheetah and Ant with a velocity cost and leg-loss tasks.

- :func:`make_env` / ``gymnasium.make("safecl/AntVelocity-v0", task="back")``: one environment,
  Gymnasium's standard 5-tuple step with the per-step safety cost in ``info["cost"]``;
- :func:`as_safety_gymnasium`: the same environment with Safety-Gymnasium's 6-tuple step;
- :func:`make_vec_env`, :func:`set_vec_task`: seeded vector environments whose sub-environments
  switch task together;
- :func:`get_env_state` / :func:`set_env_state` (and the ``vec`` versions): exact checkpoints;
- :class:`TaskSchedule`: the order and length of the tasks (the paper's 8 x 1M steps);
- :func:`render_task`, :func:`render_gallery`, :func:`save_png`: headless stills (paper Fig. 1);
- :class:`ModelEdit`: a fault as data, for new tasks through ``extra_tasks=``;
- :class:`RobotSpec`, :func:`register_robot`: a robot as data, and how a new one joins
  :data:`ROBOT_SPECS`;
- :func:`task_table`, :func:`lost_leg_contacts`, :func:`plot_velocity_rollouts`: the book's
  overview of the tasks.

Importing this package registers ``safecl/HalfCheetahVelocity-v0`` and ``safecl/AntVelocity-v0``.
"""

from __future__ import annotations

from safecl.envs.faults import ModelEdit, TaskEdits, TaskSwitcher
from safecl.envs.make import make_env, register_envs
from safecl.envs.overview import lost_leg_contacts, plot_velocity_rollouts, task_table
from safecl.envs.render import render_gallery, render_task, save_png
from safecl.envs.robots import (
    ANT,
    HALFCHEETAH,
    ROBOT_SPECS,
    STUDY_ROBOTS,
    Camera,
    RobotSpec,
    check_fault_model,
    check_task,
    clean_leg_loss,
    get_robot,
    register_robot,
    unregister_robot,
)
from safecl.envs.schedule import TaskSchedule
from safecl.envs.state import get_env_state, set_env_state
from safecl.envs.vector import get_vec_env_state, make_vec_env, set_vec_env_state, set_vec_task
from safecl.envs.velocity import AntVelocityEnv, HalfCheetahVelocityEnv
from safecl.envs.wrappers import FirstResetSeed, SafetyGymnasiumAdapter, as_safety_gymnasium

register_envs()

__all__ = [
    "ANT",
    "HALFCHEETAH",
    "ROBOT_SPECS",
    "STUDY_ROBOTS",
    "AntVelocityEnv",
    "Camera",
    "FirstResetSeed",
    "HalfCheetahVelocityEnv",
    "ModelEdit",
    "RobotSpec",
    "SafetyGymnasiumAdapter",
    "TaskEdits",
    "TaskSchedule",
    "TaskSwitcher",
    "as_safety_gymnasium",
    "check_fault_model",
    "check_task",
    "clean_leg_loss",
    "get_env_state",
    "get_robot",
    "get_vec_env_state",
    "lost_leg_contacts",
    "make_env",
    "make_vec_env",
    "plot_velocity_rollouts",
    "register_envs",
    "register_robot",
    "render_gallery",
    "render_task",
    "save_png",
    "set_env_state",
    "set_vec_env_state",
    "set_vec_task",
    "task_table",
    "unregister_robot",
]
