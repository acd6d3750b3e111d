"""Mid-episode checkpoints: save, restore into a different fresh env, replay bit for bit."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from envtest_helpers import ROBOT_NAMES, random_actions

from safecl.envs import ROBOT_SPECS, as_safety_gymnasium, get_env_state, make_env, set_env_state


def _play(env, actions) -> dict[str, np.ndarray]:
    out = {"obs": [], "reward": [], "cost": [], "terminated": [], "truncated": [], "resets": []}
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        for key, value in (("obs", obs), ("reward", reward), ("cost", info["cost"]),
                           ("terminated", terminated), ("truncated", truncated)):
            out[key].append(value)
        if terminated or truncated:
            obs, _ = env.reset()  # reset noise comes from the restored generator
            out["resets"].append(obs)
    return {k: np.asarray(v) for k, v in out.items()}


def _assert_same(a, b):
    for key in a:
        assert a[key].tobytes() == b[key].tobytes(), key


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("before", [37, 980])
def test_restore_into_another_env_replays_exactly(robot, before):
    """37 steps in, and 980 steps in, so that the replay crosses the 1000-step time limit."""
    act = ROBOT_SPECS[robot].act_size
    actions = random_actions(before + 50, act, seed=21) * 0.3  # gentle: the Ant stays healthy
    env = make_env(robot, "back")
    env.reset(seed=8)
    for action in actions[:before]:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    state = pickle.loads(pickle.dumps(get_env_state(env)))
    expected = _play(env, actions[before:])

    other = make_env(robot, "front")  # another task, another seed, other steps
    other.reset(seed=99)
    for action in random_actions(5, act, seed=1):
        other.step(action)
    set_env_state(other, state)
    assert other.unwrapped.task == "back"
    replay = _play(other, actions[before:])
    _assert_same(expected, replay)
    if before == 980:
        assert replay["truncated"].sum() == 1 and len(replay["resets"]) >= 1


def test_state_is_plain_data():
    env = make_env("ant", "front", fault_model="clean")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    state = get_env_state(env)
    assert state["task"] == "front" and state["fault_model"] == "clean" and state["robot"] == "ant"
    assert isinstance(state["mj_state"], np.ndarray) and state["mj_state"].dtype == np.float64
    chain = [w["class"] for w in state["wrappers"]]
    assert chain == ["TimeLimit", "OrderEnforcing", "PassiveEnvChecker"]
    assert state["wrappers"][0]["state"] == {"elapsed_steps": 1}

    def plain(x):
        if isinstance(x, dict):
            return all(isinstance(k, str) and plain(v) for k, v in x.items())
        if isinstance(x, list):
            return all(plain(v) for v in x)
        return x is None or isinstance(x, (bool, int, float, str, np.ndarray))

    assert plain(state)


def test_restore_before_first_reset_and_wrapped():
    env = as_safety_gymnasium(make_env("halfcheetah"))
    env.reset(seed=2)
    for _ in range(3):
        env.step(env.action_space.sample())
    state = get_env_state(env)
    fresh = as_safety_gymnasium(make_env("halfcheetah", "back"))  # never reset
    set_env_state(fresh, state)
    action = np.full(6, 0.2, dtype=np.float32)
    assert np.array_equal(env.step(action)[0], fresh.step(action)[0])


def test_mismatched_states_are_refused():
    cheetah = make_env("halfcheetah")
    cheetah.reset(seed=0)
    state = get_env_state(cheetah)
    with pytest.raises(ValueError, match="robot"):
        set_env_state(make_env("ant"), state)
    with pytest.raises(ValueError, match="fault_model"):
        set_env_state(make_env("halfcheetah", fault_model="clean"), state)
    with pytest.raises(ValueError, match="wrappers"):
        set_env_state(as_safety_gymnasium(make_env("halfcheetah")), state)
    with pytest.raises(ValueError, match="format"):
        set_env_state(cheetah, {"mj_state": []})
