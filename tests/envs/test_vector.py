"""Vector envs: seeding, SAME_STEP autoreset with the cost of every step, task switch, state."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from safecl.envs import (
    ModelEdit,
    get_vec_env_state,
    make_vec_env,
    set_vec_env_state,
    set_vec_task,
)


def _run(vec, actions):
    obs, _ = vec.reset()  # no seed: the sub-envs' seeds are seed + i
    out = [obs]
    for a in actions:
        obs, reward, terminated, truncated, info = vec.step(a)
        out.append(obs)
        out.append(reward[:, None])
    return np.concatenate([np.asarray(o).reshape(len(o), -1) for o in out], axis=1)


def _actions(n, num_envs, size, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (n, num_envs, size)).astype(np.float32)


def test_same_seed_same_trajectories_other_seed_differs():
    actions = _actions(15, 3, 6)
    a = _run(make_vec_env("halfcheetah", 3, seed=10), actions)
    b = _run(make_vec_env("halfcheetah", 3, seed=10), actions)
    c = _run(make_vec_env("halfcheetah", 3, seed=11), actions)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)
    assert not np.array_equal(a[0], a[1])  # sub-envs differ from each other
    # sub-env 1 of seed 10 starts like sub-env 0 of seed 11: seeds are seed + i
    assert np.array_equal(a[1, :17], c[0, :17])


def test_vec_env_kind_and_action_space_seeding():
    vec = make_vec_env("ant", 2, seed=4)
    assert isinstance(vec, SyncVectorEnv)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert vec.single_observation_space.shape == (27,) and vec.single_action_space.shape == (8,)
    again = make_vec_env("ant", 2, seed=4)
    assert np.array_equal(vec.action_space.sample(), again.action_space.sample())
    assert np.array_equal(vec.envs[1].action_space.sample(), again.envs[1].action_space.sample())


def test_cost_of_every_step_including_autoreset_steps():
    vec = make_vec_env("halfcheetah", 2, seed=0, max_episode_steps=5)
    vec.reset()
    for t in range(1, 11):
        _, _, terminated, truncated, info = vec.step(vec.action_space.sample())
        assert info["cost"].shape == (2,) and info["cost"].dtype == np.float64
        assert info["_cost"].all()
        assert set(np.unique(info["cost"])) <= {0.0, 1.0}
        if t % 5 == 0:
            assert truncated.all()
            assert info["final_obs"][0].shape == (17,)
            final = info["final_info"]
            np.testing.assert_array_equal(info["cost"], final["cost"])
            np.testing.assert_array_equal(info["x_velocity"], final["x_velocity"])
            assert np.all(info["x_velocity"] != 0.0)
            # positions describe the returned (reset) observation, not the finished episode
            assert not np.array_equal(info["x_position"], final["x_position"])
        else:
            assert "final_obs" not in info


def test_set_vec_task_switches_every_sub_env():
    vec = make_vec_env("ant", 3, seed=1, fault_model="clean")
    assert vec.get_attr("task") == ("nominal",) * 3
    set_vec_task(vec, "front")
    assert vec.get_attr("task") == ("front",) * 3
    assert all(e.unwrapped.model.geom_contype[e.unwrapped.model.geom("left_ankle_geom").id] == 0
               for e in vec.envs)
    with pytest.raises(ValueError, match="valid tasks: nominal, back, front"):
        set_vec_task(vec, "sideways")
    assert vec.get_attr("task") == ("front",) * 3


def test_vec_state_round_trip_mid_episode():
    actions = _actions(30, 2, 6, seed=5)
    vec = make_vec_env("halfcheetah", 2, seed=3, task="back", max_episode_steps=20)
    vec.reset()
    for a in actions[:12]:
        vec.step(a)
    states = get_vec_env_state(vec)
    assert len(states) == 2 and states[0]["wrappers"][0]["class"] == "FirstResetSeed"
    expected = [vec.step(a) for a in actions[12:]]  # crosses the 20-step time limit

    other = make_vec_env("halfcheetah", 2, seed=77, task="front", max_episode_steps=20)
    other.reset()
    set_vec_env_state(other, states)
    assert other.get_attr("task") == ("back", "back")
    for a, (obs, reward, term, trunc, info) in zip(actions[12:], expected):
        obs2, reward2, term2, trunc2, info2 = other.step(a)
        assert obs.tobytes() == obs2.tobytes() and reward.tobytes() == reward2.tobytes()
        assert np.array_equal(trunc, trunc2) and np.array_equal(info["cost"], info2["cost"])
    with pytest.raises(ValueError, match="2 environments"):
        set_vec_env_state(other, states[:1])


def test_async_vec_env_switches_and_checkpoints():
    actions = _actions(6, 2, 8, seed=9)
    vec = make_vec_env("ant", 2, seed=2, asynchronous=True, task="back")
    try:
        vec.reset()
        set_vec_task(vec, "front")
        assert vec.get_attr("task") == ("front", "front")
        vec.step(actions[0])
        states = get_vec_env_state(vec)
        expected = [vec.step(a)[0] for a in actions[1:]]
        set_vec_env_state(vec, states)
        replay = [vec.step(a)[0] for a in actions[1:]]
        assert all(x.tobytes() == y.tobytes() for x, y in zip(expected, replay))
        _, _, _, _, info = vec.step(actions[0])
        assert info["cost"].shape == (2,)
    finally:
        vec.close()


def test_vec_env_with_a_custom_task():
    weak = ModelEdit("actuator_gear", ("hip_1", "hip_2"), scale=0.5, name_kind="joint")
    extra = {"weak": (weak,)}
    vec = make_vec_env("ant", 2, seed=0, task="weak", extra_tasks=extra)
    assert vec.get_attr("task") == ("weak", "weak")
    set_vec_task(vec, "nominal")
    assert vec.get_attr("tasks")[0][-1] == "weak"


def test_bad_vector_arguments():
    with pytest.raises(ValueError, match="valid robots: halfcheetah, ant"):
        make_vec_env("hopper", 2, seed=0)
    with pytest.raises(ValueError, match="num_envs"):
        make_vec_env("ant", 0, seed=0)
    with pytest.raises(ValueError, match="seed"):
        make_vec_env("ant", 2, seed=-1)
    with pytest.raises(ValueError, match="valid tasks"):
        make_vec_env("ant", 2, seed=0, task="middle")
