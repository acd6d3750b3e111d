"""Repair is exact: after any task sequence ending in nominal, all equals a fresh env."""

from __future__ import annotations

import numpy as np
import pytest
from envtest_helpers import (
    FAULT_MODEL_NAMES,
    ROBOT_NAMES,
    differing_arrays,
    model_arrays,
    random_actions,
    rollout,
)

from safecl.envs import ROBOT_SPECS, make_env

SEQUENCES = (
    ("back", "nominal"),
    ("front", "back", "front", "nominal"),
    ("back", "back", "nominal", "front", "nominal"),
)


def _assert_same(a: dict, b: dict) -> None:
    for key in a:
        assert a[key].shape == b[key].shape, key
        assert a[key].tobytes() == b[key].tobytes(), key  # bit for bit


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("fault_model", FAULT_MODEL_NAMES)
def test_nominal_after_any_task_sequence_is_a_fresh_env(robot, fault_model):
    actions = random_actions(120, ROBOT_SPECS[robot].act_size, seed=7)
    fresh_env = make_env(robot, fault_model=fault_model)
    fresh_model = model_arrays(fresh_env.unwrapped.model)
    reference = rollout(fresh_env, actions, seed=11)
    for sequence in SEQUENCES:
        env = make_env(robot, sequence[0], fault_model=fault_model)
        for task in sequence:
            env.unwrapped.set_task(task)
            env.reset(seed=1)
            env.step(actions[0])  # run a little in every task
        assert env.unwrapped.task == "nominal"
        assert differing_arrays(fresh_model, model_arrays(env.unwrapped.model)) == []
        _assert_same(reference, rollout(env, actions, seed=11))


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_same_seed_same_trajectory_other_seed_differs(robot):
    actions = random_actions(60, ROBOT_SPECS[robot].act_size, seed=3)
    a = rollout(make_env(robot, "back"), actions, seed=5)
    b = rollout(make_env(robot, "back"), actions, seed=5)
    _assert_same(a, b)
    c = rollout(make_env(robot, "back"), actions, seed=6)
    assert not np.array_equal(a["obs"][0], c["obs"][0])


def test_faulted_task_made_directly_equals_switched_into():
    actions = random_actions(80, 8, seed=2)
    direct = rollout(make_env("ant", "front", fault_model="clean"), actions, seed=4)
    env = make_env("ant", "back", fault_model="clean")
    env.unwrapped.set_task("nominal")
    env.unwrapped.set_task("front")
    _assert_same(direct, rollout(env, actions, seed=4))


def test_task_properties_and_bad_task_name():
    env = make_env("halfcheetah", "back", fault_model="clean")
    base = env.unwrapped
    assert (base.task, base.fault_model) == ("back", "clean")
    assert base.tasks == ("nominal", "back", "front")
    with pytest.raises(ValueError, match="valid tasks: nominal, back, front"):
        base.set_task("left")
    assert base.task == "back"  # a refused switch changes nothing
