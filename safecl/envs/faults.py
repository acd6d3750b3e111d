"""Faults as data: a task is a tuple of edits to named fields of a compiled MuJoCo model.

A broken leg, a weak motor, a heavier torso or a slippery foot are all the same kind of thing: a
few numbers in ``mujoco.MjModel`` changed from their nominal values. This module keeps that idea
literal. A :class:`ModelEdit` names one model field (``"geom_size"``, ``"body_mass"``,
``"actuator_gear"``, ...), the elements it touches by name, and either a factor (``scale``) or a
value (``set_to``). A task is a tuple of edits; a robot declares its tasks per fault model as plain
data (see :mod:`safecl.envs.robots`), and a new fault is one new entry, for example::

    weak_motor = (ModelEdit("actuator_gear", ("bthigh", "fthigh"), scale=0.5),)

:class:`TaskSwitcher` owns the switching rule of the study (spec §1: "between missions the robot is
repaired"): every switch first restores the nominal model from a snapshot taken at construction,
then applies the new task's edits, then recomputes MuJoCo's derived constants with
``mj_setConst``. The snapshot holds every field any task edits plus every field ``mj_setConst``
derives, so returning to nominal restores the compiled model bit for bit without relying on
``mj_setConst`` reproducing the compiler's arithmetic.

Why ``mj_setConst``: MuJoCo reads ``body_mass``, ``body_inertia`` and ``body_pos`` directly in
every step, but some quantities derived from them at compile time are not recomputed by a step:
``body_subtreemass`` (used to place the centre-of-mass frame, hence ``cfrc_ext``), and the inverse
weights ``body_invweight0``/``dof_invweight0`` (used to scale the softness of contacts and joint
limits). Without the recomputation a light leg would keep the constraint softness of a heavy one.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import mujoco
import numpy as np

#: Tasks are tuples of edits; the empty tuple is the nominal robot.
TaskEdits = tuple["ModelEdit", ...]

# The element kind addressed by a model field, from the field's prefix (MuJoCo's naming scheme).
_FIELD_PREFIX_KIND: Mapping[str, str] = MappingProxyType(
    {
        "geom": "geom",
        "body": "body",
        "jnt": "joint",
        "dof": "dof",
        "actuator": "actuator",
        "site": "site",
        "tendon": "tendon",
        "cam": "camera",
        "light": "light",
        "sensor": "sensor",
        "eq": "equality",
    }
)

_KIND_OBJ: Mapping[str, mujoco.mjtObj] = MappingProxyType(
    {
        "geom": mujoco.mjtObj.mjOBJ_GEOM,
        "body": mujoco.mjtObj.mjOBJ_BODY,
        "joint": mujoco.mjtObj.mjOBJ_JOINT,
        "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
        "site": mujoco.mjtObj.mjOBJ_SITE,
        "tendon": mujoco.mjtObj.mjOBJ_TENDON,
        "camera": mujoco.mjtObj.mjOBJ_CAMERA,
        "light": mujoco.mjtObj.mjOBJ_LIGHT,
        "sensor": mujoco.mjtObj.mjOBJ_SENSOR,
        "equality": mujoco.mjtObj.mjOBJ_EQUALITY,
    }
)

_KIND_COUNT: Mapping[str, str] = MappingProxyType(
    {
        "geom": "ngeom",
        "body": "nbody",
        "joint": "njnt",
        "dof": "nv",
        "actuator": "nu",
        "site": "nsite",
        "tendon": "ntendon",
        "camera": "ncam",
        "light": "nlight",
        "sensor": "nsensor",
        "equality": "neq",
    }
)

# (field kind, name kind) pairs where names of one kind select rows of another.
_NAME_KIND_CONVERSIONS = frozenset(
    {("body", "geom"), ("body", "joint"), ("dof", "joint"), ("actuator", "joint")}
)

# Model arrays that mj_setConst (re)computes from masses, inertias, placements and geom sizes.
# They join the nominal snapshot so that restoring nominal is exact. A test checks that this list
# covers every array mj_setConst changes in the installed MuJoCo.
SETCONST_FIELDS: tuple[str, ...] = (
    "body_subtreemass",
    "body_invweight0",
    "dof_invweight0",
    "dof_M0",
    "tendon_invweight0",
    "tendon_length0",
    "tendon_lengthspring",
    "actuator_acc0",
    "actuator_length0",
    "cam_pos0",
    "cam_poscom0",
    "cam_mat0",
    "light_pos0",
    "light_poscom0",
    "light_dir0",
    "qpos_spring",
    # MuJoCo 3.x also refreshes bounding volumes, frame flags and margins from geoms and bodies
    "geom_rbound",
    "geom_aabb",
    "bvh_aabb",
    "dof_length",
    "body_sameframe",
    "geom_sameframe",
    "site_sameframe",
    "body_margin",
    "body_contype",
    "body_conaffinity",
    "jnt_actuatorid",
)

# model.stat values mj_setConst may update (meaninertia scales the solver tolerances).
_STAT_FIELDS: tuple[str, ...] = ("meaninertia", "meanmass", "meansize", "extent", "center")


def field_kind(field: str) -> str:
    """The element kind (``"geom"``, ``"body"``, ``"joint"``, ...) whose rows ``field`` holds."""
    prefix = field.split("_", 1)[0]
    if prefix not in _FIELD_PREFIX_KIND or "_" not in field:
        known = ", ".join(f"{p}_*" for p in _FIELD_PREFIX_KIND)
        raise ValueError(
            f"ModelEdit field {field!r}: unsupported field; supported families: {known}"
        )
    return _FIELD_PREFIX_KIND[prefix]


@dataclass(frozen=True)
class ModelEdit:
    """One edit of one MuJoCo model field for a set of named elements.

    Attributes:
        field: name of an ``mujoco.MjModel`` array with one row per element, e.g. ``"geom_size"``,
            ``"body_mass"``, ``"body_pos"``, ``"actuator_gear"``, ``"geom_friction"``.
        names: the elements' names in the model XML. For ``dof_*`` fields they are joint names.
        scale: multiply the selected values by this factor, or
        set_to: overwrite them with this value (a number, or a row broadcast over the selection).
            Exactly one of ``scale`` and ``set_to`` is given.
        name_kind: the kind the names refer to, when it differs from the field's kind. ``"geom"``
            for a ``body_*`` field edits the bodies that own those geoms (the Ant's lower-leg
            bodies have no names, so a leg is named by its geoms); ``"joint"`` for ``body_*`` or
            ``dof_*`` fields edits the joints' bodies or degrees of freedom, and for
            ``actuator_*`` fields the actuators that drive those joints (the Ant's motors have
            no names: ``ModelEdit("actuator_gear", ("hip_1",), scale=0.5, name_kind="joint")``).
        subtree: for ``body_*`` fields, also edit every descendant of the selected bodies.
        column: edit only this column of a 2-D field (``geom_rgba`` column 3 is the alpha).
    """

    field: str
    names: tuple[str, ...]
    scale: float | None = None
    set_to: float | tuple[float, ...] | None = None
    name_kind: str | None = None
    subtree: bool = False
    column: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.names, str):
            object.__setattr__(self, "names", (self.names,))
        else:
            object.__setattr__(self, "names", tuple(self.names))
        if not self.names or not all(isinstance(n, str) and n for n in self.names):
            raise ValueError(f"ModelEdit({self.field!r}): names must be non-empty strings")
        if (self.scale is None) == (self.set_to is None):
            raise ValueError(f"ModelEdit({self.field!r}): give exactly one of scale= and set_to=")
        if isinstance(self.set_to, list):
            object.__setattr__(self, "set_to", tuple(self.set_to))
        kind = field_kind(self.field)
        if self.name_kind is not None and self.name_kind != kind:
            if (kind, self.name_kind) not in _NAME_KIND_CONVERSIONS:
                allowed = sorted(
                    f"{nk} names for {fk}_* fields" for fk, nk in _NAME_KIND_CONVERSIONS
                )
                raise ValueError(
                    f"ModelEdit({self.field!r}): name_kind={self.name_kind!r} is not supported; "
                    f"supported: {', '.join(allowed)}"
                )
        if self.subtree and kind != "body":
            raise ValueError(
                f"ModelEdit({self.field!r}): subtree=True applies to body_* fields only"
            )

    @property
    def kind(self) -> str:
        """The element kind of the edited field."""
        return field_kind(self.field)

    def rows(self, model: mujoco.MjModel) -> np.ndarray:
        """The row indices of ``model.<field>`` this edit touches; ValueError for unknown names."""
        kind = self.kind
        name_kind = self.name_kind or ("joint" if kind == "dof" else kind)
        ids = np.array([_name_to_id(model, name_kind, n) for n in self.names], dtype=np.int64)
        if kind == "body" and name_kind == "geom":
            ids = model.geom_bodyid[ids].astype(np.int64)
        elif kind == "body" and name_kind == "joint":
            ids = model.jnt_bodyid[ids].astype(np.int64)
        elif kind == "dof":
            ids = np.concatenate([_joint_dofs(model, j) for j in ids])
        elif kind == "actuator" and name_kind == "joint":
            ids = np.concatenate([_joint_actuators(model, j, n) for j, n in zip(ids, self.names)])
        if self.subtree:
            ids = _with_descendants(model, ids)
        return np.unique(ids)

    def check(self, model: mujoco.MjModel) -> None:
        """Raise ValueError unless this edit can be applied to ``model``."""
        arr = _field_array(model, self.field, self.kind)
        self.rows(model)
        if self.column is not None and (arr.ndim != 2 or not 0 <= self.column < arr.shape[1]):
            raise ValueError(
                f"ModelEdit({self.field!r}): column={self.column} is out of range for a field of "
                f"shape {arr.shape}"
            )
        if self.scale is not None and not np.issubdtype(arr.dtype, np.floating):
            raise ValueError(
                f"ModelEdit({self.field!r}): scale= needs a floating-point field; "
                f"{self.field} has dtype {arr.dtype}, use set_to="
            )
        target_shape = arr[self.rows(model)].shape
        if self.column is not None:
            target_shape = target_shape[:1]
        if self.set_to is not None:
            try:
                np.broadcast_to(np.asarray(self.set_to), target_shape)
            except ValueError:
                raise ValueError(
                    f"ModelEdit({self.field!r}): set_to={self.set_to!r} does not fit the "
                    f"selected values of shape {target_shape}"
                ) from None

    def apply(self, model: mujoco.MjModel) -> None:
        """Apply the edit in place to ``model`` (generic over ``model.<field>[rows]``)."""
        self.check(model)
        arr = getattr(model, self.field)
        rows = self.rows(model)
        index = (rows,) if self.column is None else (rows, self.column)
        if self.scale is not None:
            arr[index] = arr[index] * self.scale
        else:
            arr[index] = np.broadcast_to(np.asarray(self.set_to, dtype=arr.dtype), arr[index].shape)


def _field_array(model: mujoco.MjModel, field: str, kind: str) -> np.ndarray:
    arr = getattr(model, field, None)
    count = getattr(model, _KIND_COUNT[kind])
    if not isinstance(arr, np.ndarray) or arr.ndim == 0 or arr.shape[0] != count:
        prefix = field.split("_", 1)[0] + "_"
        candidates = sorted(
            name
            for name in dir(model)
            if name.startswith(prefix)
            and isinstance(getattr(model, name, None), np.ndarray)
            and getattr(model, name).ndim > 0
            and getattr(model, name).shape[0] == count
        )
        raise ValueError(
            f"ModelEdit: the model has no per-{kind} field {field!r}; "
            f"per-{kind} fields: {', '.join(candidates)}"
        )
    return arr


def _element_names(model: mujoco.MjModel, kind: str) -> list[str]:
    obj = _KIND_OBJ[kind]
    count = getattr(model, _KIND_COUNT[kind])
    names = (mujoco.mj_id2name(model, obj, i) for i in range(count))
    return [n for n in names if n]


def _name_to_id(model: mujoco.MjModel, kind: str, name: str) -> int:
    if kind not in _KIND_OBJ:
        raise ValueError(f"ModelEdit: cannot look up names of kind {kind!r}")
    idx = mujoco.mj_name2id(model, _KIND_OBJ[kind], name)
    if idx < 0:
        valid = ", ".join(_element_names(model, kind))
        raise ValueError(f"ModelEdit: the model has no {kind} named {name!r}; {kind}s: {valid}")
    return int(idx)


def _joint_dofs(model: mujoco.MjModel, joint: int) -> np.ndarray:
    ndof = {
        mujoco.mjtJoint.mjJNT_FREE: 6,
        mujoco.mjtJoint.mjJNT_BALL: 3,
        mujoco.mjtJoint.mjJNT_SLIDE: 1,
        mujoco.mjtJoint.mjJNT_HINGE: 1,
    }[mujoco.mjtJoint(model.jnt_type[joint])]
    start = int(model.jnt_dofadr[joint])
    return np.arange(start, start + ndof, dtype=np.int64)


def _joint_actuators(model: mujoco.MjModel, joint: int, name: str) -> np.ndarray:
    """The actuators that drive ``joint`` directly (the Ant's motors have no names)."""
    by_joint = model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT
    found = np.flatnonzero(by_joint & (model.actuator_trnid[:, 0] == joint))
    if found.size == 0:
        raise ValueError(f"ModelEdit: no actuator drives joint {name!r}")
    return found.astype(np.int64)


def _with_descendants(model: mujoco.MjModel, bodies: np.ndarray) -> np.ndarray:
    """``bodies`` plus all their descendants (MuJoCo numbers a parent before its children)."""
    selected = np.zeros(model.nbody, dtype=bool)
    selected[bodies] = True
    for b in range(1, model.nbody):
        if selected[model.body_parentid[b]]:
            selected[b] = True
    return np.flatnonzero(selected)


def edited_fields(tasks: Iterable[TaskEdits]) -> tuple[str, ...]:
    """The sorted names of all fields that any of ``tasks`` edits."""
    return tuple(sorted({edit.field for edits in tasks for edit in edits}))


class TaskSwitcher:
    """Switch one MuJoCo model between named tasks: restore nominal, then apply the task's edits.

    The snapshot is taken from ``model`` at construction, which must be the nominal model. All
    task edits are checked against the model at construction, so a task naming a geom or body
    the model does not have fails at once with the list of valid names.
    """

    def __init__(self, model: mujoco.MjModel, tasks: Mapping[str, TaskEdits]) -> None:
        if "nominal" not in tasks or tasks["nominal"]:
            raise ValueError("TaskSwitcher: the task table needs a 'nominal' task with no edits")
        for name, edits in tasks.items():
            for edit in edits:
                if not isinstance(edit, ModelEdit):
                    raise ValueError(f"task {name!r}: expected ModelEdit entries, got {edit!r}")
                try:
                    edit.check(model)
                except ValueError as exc:
                    raise ValueError(f"task {name!r}: {exc}") from None
        self._model = model
        self._tasks: Mapping[str, TaskEdits] = MappingProxyType(dict(tasks))
        fields = set(edited_fields(self._tasks.values()))
        fields.update(f for f in SETCONST_FIELDS if isinstance(getattr(model, f, None), np.ndarray))
        self._nominal = {f: getattr(model, f).copy() for f in sorted(fields)}
        self._nominal_stat = {s: np.copy(getattr(model.stat, s)) for s in _STAT_FIELDS}
        self._scratch = mujoco.MjData(model)  # mj_setConst works on a data; never the live one
        self._active = "nominal"

    @property
    def tasks(self) -> tuple[str, ...]:
        """Names of the available tasks, in declaration order."""
        return tuple(self._tasks)

    @property
    def active(self) -> str:
        """The name of the task currently applied to the model."""
        return self._active

    def edits(self, name: str) -> TaskEdits:
        """The edits that make up task ``name``."""
        self._check_name(name)
        return self._tasks[name]

    def restore_nominal(self) -> None:
        """Copy the snapshot back: the model is the compiled nominal model again, bit for bit."""
        for field, value in self._nominal.items():
            getattr(self._model, field)[...] = value
        for stat, value in self._nominal_stat.items():
            target = getattr(self._model.stat, stat)
            if isinstance(target, np.ndarray):
                target[...] = value
            else:
                setattr(self._model.stat, stat, value.item())
        self._active = "nominal"

    def switch(self, name: str) -> None:
        """Make ``name`` the active task: restore nominal, apply its edits, refresh constants."""
        self._check_name(name)
        self.restore_nominal()
        edits = self._tasks[name]
        for edit in edits:
            edit.apply(self._model)
        if edits:
            mujoco.mj_setConst(self._model, self._scratch)
        self._active = name

    def _check_name(self, name: str) -> None:
        if name not in self._tasks:
            raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(self._tasks)}")
