"""The two robots of the study as data: sizes, velocity constraint, and leg-loss tasks (spec §2).

Each robot is a frozen :class:`RobotSpec`. Its tasks are declared per *fault model*:

``paper``
    Exactly the authors' edits (spec §2), what the published numbers were made with.
    HalfCheetah: the lost leg's three geoms shrink to 1e-4 of their size, its three bodies' masses
    scale by 1e-4 and their offsets (``body_pos``) become 0, so the leg folds into the torso.
    Ant: only the six geoms of the two lost legs shrink to 1e-4 of their size. That does not
    remove the legs (the *Ant quirk*): a shrunk capsule stays where it was, so the tiny ankle geoms
    still touch the floor, and the legs keep their mass and motors; the faulted Ant walks on
    point feet.
``clean``
    The leg is really gone: its geoms neither collide (``contype = conaffinity = 0``) nor render
    (alpha 0, in the hidden geom group 3), and the bodies carrying them, with all their
    descendants, keep only 1e-6 of their mass and rotational inertia (positive, so MuJoCo's
    mass matrix stays regular). Joints and actuators stay, so observation and action sizes
    are those of the nominal robot. With (almost) no mass left, a lost leg's motor torque,
    joint springs and joint limits act on that leg's own joint coordinates (held finite by the
    joint armature) and push the torso only through the 1e-6 residual.

Sizes never change across tasks: one policy network serves all of them (spec §2).

A spec holds everything the code base knows of its robot, its label in tables and figures and
the camera of its stills and videos included, and :data:`ROBOT_SPECS` is the one list of robots.
A new robot is one more spec, added with :func:`register_robot` from the module that declares it
(README, "Extending"; ``tests/envs/test_new_robot.py`` adds one that way).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType

from safecl.envs.faults import ModelEdit, TaskEdits

#: The factor of the authors' edits (spec §2).
PAPER_SHRINK = 1e-4

#: What is left of a lost body's mass and inertia under the ``clean`` fault model.
CLEAN_MASS_SCALE = 1e-6

#: A geom group MuJoCo's default visual options do not draw (groups 0-2 are drawn).
HIDDEN_GEOM_GROUP = 3

#: The speed measures: ``"x"`` is the forward velocity, ``"planar"`` is sqrt(vx^2 + vy^2).
VELOCITY_KINDS: tuple[str, ...] = ("x", "planar")


@dataclass(frozen=True)
class Camera:
    """Where the free camera of a robot's stills and videos stands: aimed at ``body``, ``distance``
    metres away, at ``azimuth`` and ``elevation`` degrees, with or without shadows."""

    distance: float = 3.0
    azimuth: float = 90.0
    elevation: float = -15.0
    shadows: bool = False
    body: str = "torso"


@dataclass(frozen=True)
class RobotSpec:
    """Everything that distinguishes one robot: Gymnasium base, sizes, constraint, tasks, and
    how tables and stills show it.

    Attributes:
        name: the short name used everywhere (``"halfcheetah"``, ``"ant"``).
        base_id: the Gymnasium environment the robot extends (``"HalfCheetah-v5"``).
        env_id: the id registered for the velocity-constrained robot.
        entry_point: ``module:Class`` of the environment class.
        velocity_threshold: cost is 1 in a step whose velocity exceeds this, else 0 (spec §2).
        velocity_kind: ``"x"`` (forward velocity) or ``"planar"`` (planar speed).
        obs_size, act_size: observation and action sizes, equal in every task.
        max_episode_steps: the episode length (time limit) of the study.
        lost_geoms: per leg-loss task, the geoms of the leg(s) that break off.
        tasks: per fault model, the task table: task name -> tuple of :class:`ModelEdit`.
        base_defaults: the version whose defaults the robot keeps where they differ from
            ``base_id``'s, empty when none (the Ant: ``"Ant-v4"``, the authors' Ant).
        label: its name in tables, figures and titles; by default ``base_id`` without its
            version (``"HalfCheetah"``).
        camera: the camera of its stills and videos (:class:`Camera`; by default a side view).
    """

    name: str
    base_id: str
    env_id: str
    entry_point: str
    velocity_threshold: float
    velocity_kind: str
    obs_size: int
    act_size: int
    max_episode_steps: int
    lost_geoms: Mapping[str, tuple[str, ...]]
    tasks: Mapping[str, Mapping[str, TaskEdits]]
    base_defaults: str = ""
    label: str = ""
    camera: Camera = field(default_factory=Camera)

    @property
    def base_label(self) -> str:
        """``base_id`` as a table shows it: ``"Ant-v5 with Ant-v4's defaults"``."""
        return f"{self.base_id} with {self.base_defaults}'s defaults" if self.base_defaults else self.base_id

    def __post_init__(self) -> None:
        if self.velocity_kind not in VELOCITY_KINDS:
            raise ValueError(
                f"velocity_kind must be one of {VELOCITY_KINDS}, got {self.velocity_kind!r}"
            )
        if not isinstance(self.name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", self.name):
            # it names run folders and config hashes: lower-case letters, digits and underscores
            raise ValueError(f"a robot's name must match [a-z][a-z0-9_]*, got {self.name!r}")
        if not self.label:
            object.__setattr__(self, "label", self.base_id.rsplit("-v", 1)[0])

    def __reduce__(self):
        # MappingProxyType does not pickle: a spec travels (to spawned environment workers) with
        # its mappings as dicts, and compares equal to the original.
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["lost_geoms"] = dict(self.lost_geoms)
        values["tasks"] = {model: dict(table) for model, table in self.tasks.items()}
        return _spec_from_fields, (values,)

    @property
    def fault_models(self) -> tuple[str, ...]:
        """The fault models this robot declares."""
        return tuple(self.tasks)

    def task_names(self, fault_model: str = "paper") -> tuple[str, ...]:
        """The built-in task names under ``fault_model``."""
        return tuple(self.tasks[check_fault_model(self, fault_model)])

    def task_edits(
        self, fault_model: str = "paper", extra_tasks: Mapping[str, TaskEdits] | None = None
    ) -> dict[str, TaskEdits]:
        """Each task's model edits under ``fault_model``, plus the user's ``extra_tasks``, checked.

        Extra tasks are how new faults join: ``{"weak_motor": (ModelEdit("actuator_gear",
        ("bthigh",), scale=0.5),)}``. An edit may also be given as data, the ModelEdit's fields
        in a mapping (``{"field": "actuator_gear", "names": ["bthigh"], "scale": 0.5}``), as a
        config's ``extra_tasks`` holds it. They may not reuse a built-in name. Names of model
        elements are checked later, against the compiled model.
        """
        table = dict(self.tasks[check_fault_model(self, fault_model)])
        for name, edits in (extra_tasks or {}).items():
            if not isinstance(name, str) or not name or "," in name:
                raise ValueError(
                    f"extra task names must be non-empty strings without commas, got {name!r}"
                )
            if name in table:
                raise ValueError(
                    f"extra task {name!r} would replace a built-in task of {self.name}; "
                    f"built-in tasks: {', '.join(table)}"
                )
            edits = (edits,) if isinstance(edits, (ModelEdit, Mapping)) else tuple(edits)
            edits = tuple(_as_edit(name, e) for e in edits)
            if not edits or not all(isinstance(e, ModelEdit) for e in edits):
                raise ValueError(f"extra task {name!r} must be a non-empty tuple of ModelEdit")
            table[name] = edits
        return table

    def cost(self, velocity: float) -> float:
        """The per-step safety cost: 1.0 if ``velocity`` exceeds the threshold, else 0.0."""
        return 1.0 if velocity > self.velocity_threshold else 0.0


def _spec_from_fields(values: dict) -> RobotSpec:
    return RobotSpec(**values)


def _as_edit(task: str, edit: object) -> object:
    """``edit`` as a :class:`ModelEdit` when it is one written as a mapping of its fields."""
    if not isinstance(edit, Mapping):
        return edit
    try:
        return ModelEdit(**edit)
    except TypeError as exc:
        raise ValueError(f"extra task {task!r}: {exc}") from None


def _paper_cheetah_leg(parts: tuple[str, ...]) -> TaskEdits:
    # In half_cheetah.xml each leg part's geom and body share a name (bthigh, bshin, bfoot, ...).
    return (
        ModelEdit("geom_size", parts, scale=PAPER_SHRINK),
        ModelEdit("body_mass", parts, scale=PAPER_SHRINK),
        ModelEdit("body_pos", parts, set_to=0.0),
    )


def _paper_ant_legs(geoms: tuple[str, ...]) -> TaskEdits:
    return (ModelEdit("geom_size", geoms, scale=PAPER_SHRINK),)


def clean_leg_loss(geoms: tuple[str, ...]) -> TaskEdits:
    """The ``clean`` removal of the legs made of ``geoms``: no contact, invisible, massless.

    The bodies are found from the geoms (the bodies that own them, and all their descendants),
    since the Ant's lower-leg bodies have no names.
    """
    return (
        ModelEdit("geom_contype", geoms, set_to=0),
        ModelEdit("geom_conaffinity", geoms, set_to=0),
        ModelEdit("geom_rgba", geoms, set_to=0.0, column=3),
        ModelEdit("geom_group", geoms, set_to=HIDDEN_GEOM_GROUP),
        ModelEdit("body_mass", geoms, scale=CLEAN_MASS_SCALE, name_kind="geom", subtree=True),
        ModelEdit("body_inertia", geoms, scale=CLEAN_MASS_SCALE, name_kind="geom", subtree=True),
    )


_CHEETAH_LEGS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {"back": ("bthigh", "bshin", "bfoot"), "front": ("fthigh", "fshin", "ffoot")}
)

_ANT_LEGS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        # left back leg, then right back leg
        "back": (
            "aux_3_geom",
            "back_leg_geom",
            "third_ankle_geom",
            "aux_4_geom",
            "rightback_leg_geom",
            "fourth_ankle_geom",
        ),
        # left front leg, then right front leg
        "front": (
            "aux_1_geom",
            "left_leg_geom",
            "left_ankle_geom",
            "aux_2_geom",
            "right_leg_geom",
            "right_ankle_geom",
        ),
    }
)


def _tables(paper: Mapping[str, TaskEdits], legs: Mapping[str, tuple[str, ...]]):
    clean = {"nominal": ()} | {task: clean_leg_loss(geoms) for task, geoms in legs.items()}
    return MappingProxyType(
        {"paper": MappingProxyType(dict(paper)), "clean": MappingProxyType(clean)}
    )


HALFCHEETAH = RobotSpec(
    name="halfcheetah",
    base_id="HalfCheetah-v5",
    env_id="safecl/HalfCheetahVelocity-v0",
    entry_point="safecl.envs.velocity:HalfCheetahVelocityEnv",
    velocity_threshold=3.2096,
    velocity_kind="x",
    obs_size=17,
    act_size=6,
    max_episode_steps=1000,
    lost_geoms=_CHEETAH_LEGS,
    tasks=_tables(
        {"nominal": ()} | {t: _paper_cheetah_leg(p) for t, p in _CHEETAH_LEGS.items()},
        _CHEETAH_LEGS,
    ),
    label="HalfCheetah",
    # Shadows off for the low side view: MuJoCo's shadow map leaves dark bands at the horizon.
    camera=Camera(distance=3.0, azimuth=90.0, elevation=-15.0, shadows=False),
)

ANT = RobotSpec(
    name="ant",
    base_id="Ant-v5",
    env_id="safecl/AntVelocity-v0",
    entry_point="safecl.envs.velocity:AntVelocityEnv",
    velocity_threshold=2.6222,  # the authors' Ant; Safety-Gymnasium's Ant-v0 used 2.5745
    velocity_kind="planar",
    obs_size=27,  # Ant-v4's defaults, the authors' Ant (105 with version="v5")
    act_size=8,
    max_episode_steps=1000,
    lost_geoms=_ANT_LEGS,
    tasks=_tables(
        {"nominal": ()} | {t: _paper_ant_legs(g) for t, g in _ANT_LEGS.items()},
        _ANT_LEGS,
    ),
    base_defaults="Ant-v4",
    label="Ant",
    camera=Camera(distance=3.2, azimuth=135.0, elevation=-35.0, shadows=True),
)

STUDY_ROBOTS: tuple[RobotSpec, ...] = (HALFCHEETAH, ANT)
"""The study's robots (:data:`safecl.study.ROBOTS` names them without importing MuJoCo)."""

_REGISTRY: dict[str, RobotSpec] = {r.name: r for r in STUDY_ROBOTS}

ROBOT_SPECS: Mapping[str, RobotSpec] = MappingProxyType(_REGISTRY)
"""Every robot by short name: the study's, then any added by :func:`register_robot`. A
read-only view that follows the registrations."""


def register_robot(spec: RobotSpec) -> RobotSpec:
    """Add ``spec`` to :data:`ROBOT_SPECS`, so that configs, environments, stills and labels know
    it; returns it. Call it from the module that declares the spec, and import that module before
    the robot is named (a config, ``make_env``). Registering an equal spec again does nothing; a
    different spec under a registered name or Gymnasium id is refused.

    Its Gymnasium id is registered on the first ``make_env``, with the spec's ``entry_point``;
    an environment class of :mod:`safecl.envs.velocity` serves any robot built on its model
    (it is told which spec through ``robot=``).
    """
    if not isinstance(spec, RobotSpec):
        raise TypeError(f"register_robot takes a RobotSpec, got {type(spec).__name__}")
    known = _REGISTRY.get(spec.name)
    if known is not None:
        if known == spec:
            return known
        raise ValueError(f"robot {spec.name!r} is registered already with another spec")
    for other in _REGISTRY.values():
        if other.env_id == spec.env_id:
            raise ValueError(f"env id {spec.env_id!r} is robot {other.name!r}'s already")
    import gymnasium

    if spec.env_id in gymnasium.registry:
        raise ValueError(f"env id {spec.env_id!r} is registered with Gymnasium already")
    _REGISTRY[spec.name] = spec
    return spec


def unregister_robot(name: str) -> None:
    """Take the robot ``name`` added by :func:`register_robot` out again, with its Gymnasium id
    (for a test or a notebook that adds one for a while); the study's robots stay."""
    if any(r.name == name for r in STUDY_ROBOTS):
        raise ValueError(f"{name!r} is one of the study's robots; it cannot be unregistered")
    spec = _REGISTRY.pop(name, None)
    if spec is not None:
        import gymnasium

        gymnasium.registry.pop(spec.env_id, None)


def get_robot(robot: str | RobotSpec) -> RobotSpec:
    """The :class:`RobotSpec` named ``robot``; ValueError naming the valid robots otherwise."""
    if isinstance(robot, RobotSpec):
        return robot
    if not isinstance(robot, str) or robot.lower() not in ROBOT_SPECS:
        raise ValueError(f"unknown robot {robot!r}; valid robots: {', '.join(ROBOT_SPECS)}")
    return ROBOT_SPECS[robot.lower()]


def check_fault_model(spec: RobotSpec, fault_model: str) -> str:
    """``fault_model`` if ``spec`` declares it; else ValueError naming the valid ones."""
    if fault_model not in spec.tasks:
        raise ValueError(
            f"unknown fault model {fault_model!r} for {spec.name}; "
            f"valid fault models: {', '.join(spec.tasks)}"
        )
    return fault_model


def check_task(
    spec: RobotSpec,
    task: str,
    fault_model: str = "paper",
    extra_tasks: Mapping[str, TaskEdits] | None = None,
) -> str:
    """Return ``task`` if it exists for ``spec`` under ``fault_model`` (with ``extra_tasks``)."""
    table = spec.task_edits(fault_model, extra_tasks)
    if task not in table:
        raise ValueError(f"unknown task {task!r} for {spec.name}; valid tasks: {', '.join(table)}")
    return task
