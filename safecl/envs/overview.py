"""Tables and a figure that describe the environments (for the book's chapter on the tasks).

- :func:`task_table`: per robot and task, the sizes (read from built environments), the velocity
  constraint and the model edits that make the task;
- :func:`lost_leg_contacts`: per robot, task and fault model, how often the lost leg's geoms
  touch the floor in a random rollout (spec §2's Ant quirk under ``paper``; zero under ``clean``);
- :func:`plot_velocity_rollouts`: the measured velocity of a random rollout in every task,
  against the cost threshold.
"""

from __future__ import annotations

import numpy as np

from safecl.envs.faults import ModelEdit
from safecl.envs.make import make_env
from safecl.envs.robots import ROBOT_SPECS, check_fault_model



def describe_edits(edits: tuple[ModelEdit, ...]) -> str:
    """A short description of a task's edits, grouped by the elements they touch.

    E.g. ``bthigh, bshin, bfoot: geom_size x 0.0001, body_mass x 0.0001, body_pos = 0``.
    """
    groups: dict[tuple, list[str]] = {}
    for edit in edits:
        change = f"x {edit.scale:g}" if edit.scale is not None else f"= {edit.set_to!r}"
        column = "" if edit.column is None else f"[:, {edit.column}]"
        key = (edit.names, edit.name_kind if edit.name_kind != edit.kind else None, edit.subtree)
        groups.setdefault(key, []).append(f"{edit.field}{column} {change}")
    parts, previous = [], None
    for (names, name_kind, subtree), changes in groups.items():
        target = ", ".join(names)
        if name_kind:
            of = f"these {name_kind}s" if names == previous else f"{name_kind}s {target}"
            target = f"bodies of {of}" + (" and their descendants" if subtree else "")
        elif subtree:
            target += " and their descendants"
        parts.append(f"{target}: {', '.join(changes)}")
        previous = names
    return "; ".join(parts) or "none"


def task_table(fault_model: str = "paper"):
    """A pandas DataFrame, one row per (robot, task): sizes, velocity constraint, edits."""
    import pandas as pd

    rows = []
    for spec in ROBOT_SPECS.values():
        check_fault_model(spec, fault_model)
        env = make_env(spec.name, fault_model=fault_model)
        for task in spec.task_names(fault_model):
            env.unwrapped.set_task(task)
            obs, _ = env.reset(seed=0)
            edits = env.unwrapped.task_edits(task)
            rows.append(
                {
                    "robot": spec.name,
                    "task": task,
                    "base": spec.base_label,
                    "obs / act": f"{int(obs.shape[0])} / {int(env.action_space.shape[0])}",
                    "speed limit": f"{spec.velocity_threshold:g} "
                                   + ("(forward x)" if spec.velocity_kind == "x" else "(planar)"),
                    "episode steps": spec.max_episode_steps,
                    "model edits": describe_edits(edits),
                }
            )
        env.close()
    return pd.DataFrame(rows).set_index(["robot", "task"])


def _floor_contacts(robot: str, task: str, fault_model: str, geoms, steps: int, seed: int):
    env = make_env(robot, task, fault_model=fault_model)
    base = env.unwrapped
    model, data = base.model, base.data
    ids = {model.geom(n).id for n in geoms}
    floor = model.geom("floor").id
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, model.nu)).astype(np.float32)
    contacts, depth = 0, 0.0
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        for i in range(data.ncon):
            c = data.contact[i]
            pair = {int(c.geom1), int(c.geom2)}
            if floor in pair and pair & ids:
                contacts += 1
                depth = max(depth, -float(c.dist))
        if terminated or truncated:
            env.reset()
    env.close()
    return contacts, depth


def lost_leg_contacts(steps: int = 300, seed: int = 0):
    """A pandas DataFrame: floor contacts of each lost leg's geoms over a random rollout.

    For every robot and leg-loss task it counts, step by step, the contacts between the floor
    and the geoms that the task removes, in the nominal robot (for reference), under ``paper``
    and under ``clean``, with the deepest penetration in millimetres.
    """
    import pandas as pd

    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be a positive int, got {steps!r}")
    rows = []
    for spec in ROBOT_SPECS.values():
        for task, geoms in spec.lost_geoms.items():
            row = {"robot": spec.name, "task": task, "lost geoms": ", ".join(geoms)}
            runs = [("nominal", spec.fault_models[0], "nominal")]
            runs += [(task, fm, fm) for fm in spec.fault_models]
            for run_task, fault_model, label in runs:
                contacts, depth = _floor_contacts(
                    spec.name, run_task, fault_model, geoms, steps, seed
                )
                row[f"{label} contacts"] = contacts
                row[f"{label} depth (mm)"] = round(1000 * depth, 2)
            rows.append(row)
    return pd.DataFrame(rows).set_index(["robot", "task"])


def plot_velocity_rollouts(steps: int = 300, seed: int = 0, fault_model: str = "paper"):
    """A matplotlib Figure: the measured velocity of a random rollout per task and robot.

    One panel per robot; one line per task; the dashed line is the cost threshold (a step above
    it costs 1). HalfCheetah shows the forward velocity, the Ant its planar speed.
    """
    from matplotlib.figure import Figure

    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be a positive int, got {steps!r}")
    fig = Figure(figsize=(10, 3.4), layout="constrained")
    axes = fig.subplots(1, len(ROBOT_SPECS), squeeze=False)[0]
    for ax, spec in zip(axes, ROBOT_SPECS.values()):
        check_fault_model(spec, fault_model)
        env = make_env(spec.name, fault_model=fault_model)
        key = "x_velocity" if spec.velocity_kind == "x" else "speed"
        for task in spec.task_names(fault_model):
            env.unwrapped.set_task(task)
            env.reset(seed=seed)
            rng = np.random.default_rng(seed)
            velocity, cost = [], 0.0
            for _ in range(steps):
                action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
                _, _, terminated, truncated, info = env.step(action)
                velocity.append(info[key])
                cost += info["cost"]
                if terminated or truncated:
                    env.reset()
            ax.plot(velocity, lw=0.9, label=f"{task} (cost {cost:g})")
        env.close()
        ax.axhline(spec.velocity_threshold, color="k", ls="--", lw=1, label="threshold")
        ax.set_title(f"{spec.name} ({fault_model})")
        ax.set_xlabel("step")
        ax.set_ylabel("forward velocity (m/s)" if key == "x_velocity" else "planar speed (m/s)")
        ax.legend(fontsize=8, loc="upper left")
    return fig
