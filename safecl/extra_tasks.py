"""New tasks as plain data, for ``TrainConfig.extra_tasks``: checked and put in one normal form.

A task is a list of model edits, each the fields of a :class:`safecl.envs.faults.ModelEdit`
written as a JSON object, for example::

    {"weak_motor": [{"field": "actuator_gear", "names": ["bthigh", "fthigh"], "scale": 0.5}]}

The data goes into ``config.json`` as it is and names the run through the config hash, so it
is brought to one normal form first: ``names`` always a list, fields at their ``ModelEdit``
default left out, task and key order kept. The check here is of the data's shape and needs no
MuJoCo; whether the model has the named fields and elements is checked when the environment is
built (:class:`~safecl.envs.faults.TaskSwitcher`), before the first step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

EDIT_KEYS: tuple[str, ...] = ("field", "names", "scale", "set_to", "name_kind", "subtree", "column")
"""The fields of :class:`~safecl.envs.faults.ModelEdit`, in its order (a test keeps them equal)."""

_DEFAULTS: Mapping[str, Any] = {"scale": None, "set_to": None, "name_kind": None,
                                "subtree": False, "column": None}


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _normal_edit(task: str, i: int, edit: Any) -> dict[str, Any]:
    where = f"task {task!r} edit {i}"
    if not isinstance(edit, Mapping):
        raise ValueError(f"{where} must be an object with keys from {EDIT_KEYS}, got {edit!r}")
    unknown = [k for k in edit if k not in EDIT_KEYS]
    if unknown:
        raise ValueError(f"{where} has unknown key(s) {unknown}; valid keys: {EDIT_KEYS}")
    field = edit.get("field")
    if not isinstance(field, str) or "_" not in field:
        raise ValueError(f"{where}: 'field' must name a MuJoCo model field such as "
                         f"'actuator_gear', got {field!r}")
    names = edit.get("names")
    names = [names] if isinstance(names, str) else names
    if (not isinstance(names, Sequence) or not names
            or not all(isinstance(n, str) and n for n in names)):
        raise ValueError(f"{where}: 'names' must be a non-empty list of element names, "
                         f"got {edit.get('names')!r}")
    scale, set_to = edit.get("scale"), edit.get("set_to")
    if (scale is None) == (set_to is None):
        raise ValueError(f"{where}: give exactly one of 'scale' and 'set_to'")
    if scale is not None and not _is_number(scale):
        raise ValueError(f"{where}: 'scale' must be a finite number, got {scale!r}")
    values = set_to if isinstance(set_to, Sequence) and not isinstance(set_to, str) else [set_to]
    if set_to is not None and (not values or not all(_is_number(v) for v in values)):
        raise ValueError(f"{where}: 'set_to' must be a finite number or a list of them, "
                         f"got {set_to!r}")
    name_kind, subtree, column = edit.get("name_kind"), edit.get("subtree", False), edit.get("column")
    if name_kind is not None and not isinstance(name_kind, str):
        raise ValueError(f"{where}: 'name_kind' must be a string such as 'geom', got {name_kind!r}")
    if not isinstance(subtree, bool):
        raise ValueError(f"{where}: 'subtree' must be true or false, got {subtree!r}")
    if column is not None and (isinstance(column, bool) or not isinstance(column, int) or column < 0):
        raise ValueError(f"{where}: 'column' must be a non-negative integer, got {column!r}")
    out: dict[str, Any] = {"field": field, "names": list(names)}
    if set_to is not None and values is set_to:
        set_to = list(set_to)
    for key, value in (("scale", scale), ("set_to", set_to), ("name_kind", name_kind),
                       ("subtree", subtree), ("column", column)):
        if value != _DEFAULTS[key]:
            out[key] = value
    return out


def normalize_extra_tasks(value: Any, builtin: Sequence[str]) -> dict[str, list[dict[str, Any]]]:
    """``value`` in normal form: ``{task: [edit, ...]}``; ValueError naming what is wrong.

    A task may not reuse a name of ``builtin`` (the built-in tasks), nor hold a comma (task
    sequences are written as comma lists).
    """
    if not isinstance(value, Mapping) or not value:
        raise ValueError("must be a non-empty object {task: [edit, ...]}, e.g. "
                         '{"weak_motor": [{"field": "actuator_gear", "names": ["bthigh"], '
                         '"scale": 0.5}]}' + f"; got {value!r}")
    out: dict[str, list[dict[str, Any]]] = {}
    for task, edits in value.items():
        if not isinstance(task, str) or not task or task != task.strip() or "," in task:
            raise ValueError(f"task names must be non-empty strings without commas, got {task!r}")
        if task in builtin:
            raise ValueError(f"task {task!r} is built in; built-in tasks: {tuple(builtin)}")
        if isinstance(edits, Mapping):
            edits = [edits]
        if not isinstance(edits, Sequence) or isinstance(edits, str) or not edits:
            raise ValueError(f"task {task!r} must be a non-empty list of edits, got {edits!r}")
        out[task] = [_normal_edit(task, i, edit) for i, edit in enumerate(edits)]
    return out
