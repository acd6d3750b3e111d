"""The study's vocabulary in one place: its robots, tasks, fault models and task sequence.

Every module that needs one of these names imports it from here, so a word of the study is
defined once. The module imports nothing heavy (no MuJoCo, no torch): configs, metrics and
plots use it without building an environment. The robots' full descriptions (sizes, model
edits) are :mod:`safecl.envs.robots`; the algorithms are :mod:`safecl.algorithms`.
"""

from __future__ import annotations

import sys

ROBOTS: tuple[str, ...] = ("halfcheetah", "ant")
"""The two robots, MuJoCo HalfCheetah and Ant, each with a speed constraint (paper, Sec. III;
spec §2): the robots of the study's grids and chapters."""


def robot_names() -> tuple[str, ...]:
    """Every robot a run may name: :data:`ROBOTS`, then any added since by
    :func:`safecl.envs.robots.register_robot` (the registry, ``ROBOT_SPECS``).

    Read without importing MuJoCo: a robot is added only through that module, so until it has
    been imported the registry holds exactly :data:`ROBOTS` (``tests/test_algorithms.py``)."""
    robots = sys.modules.get("safecl.envs.robots")
    specs = getattr(robots, "ROBOT_SPECS", None)
    return ROBOTS if specs is None else tuple(specs)


TASKS: tuple[str, ...] = ("nominal", "back", "front")
"""The built-in tasks: the intact robot, the back leg(s) lost, the front leg(s) lost (paper,
Sec. III and Fig. 1; spec §1). Further tasks are declared as data
(``TrainConfig.extra_tasks``)."""

FAULT_MODELS: tuple[str, ...] = ("paper", "clean")
"""How a leg is lost, default first: ``paper``, the authors' model edits, quirks included;
``clean``, the leg really gone (spec §2)."""

PAPER_SEQUENCE: tuple[str, ...] = (
    "nominal", "back", "nominal", "front", "back", "nominal", "front", "nominal",
)
"""The order of the task visits in every run of the paper: nominal four times, back and front
twice each (paper, Sec. IV and Fig. 1; spec §1)."""

PAPER_STEPS_PER_TASK = 1_000_000
"""Environment steps of one task visit in the paper (paper, Sec. IV; spec §1)."""

PAPER_EPOCHS_PER_TASK = 50
"""Epochs of one task visit in the paper: 1,000,000 steps in epochs of 20,000 (spec §3)."""

PAPER_LAMBDAS: tuple[float, ...] = (0.5, 1.0, 5.0, 10.0, 25.0, 100.0)
"""The EWC strengths of the paper's lambda study (HalfCheetah, nominal then back; spec §1)."""
