"""The Ant's two versions: Ant-v4's defaults (the authors' runs) and Ant-v5's (the paper's text).

v4: 27 observations, reward = forward velocity + 1 - 0.5 |a|^2 with no contact term, and the
healthy reward paid on the terminating step too. v5: 105 observations, whose last 78 are the
external contact forces, a contact cost in the reward, and no healthy reward once unhealthy.
"""

from __future__ import annotations

import numpy as np
import pytest

from safecl.config import profile_config
from safecl.envs import make_env


def _walk(version: str, steps: int = 30):
    env = make_env("ant", version=version)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(steps):
        action = rng.uniform(-1, 1, 8).astype(np.float32)
        obs, reward, terminated, _, info = env.step(action)
        rows.append((obs, reward, info, action))
        if terminated:
            break
    return env, rows


def test_v4_has_27_observations_and_no_contact_term_in_the_reward():
    env, rows = _walk("v4")
    assert env.observation_space.shape == (27,)
    for obs, reward, info, action in rows:
        assert obs.shape == (27,)
        expected = info["x_velocity"] + 1.0 - 0.5 * float(np.sum(np.square(action)))
        assert reward == pytest.approx(expected, abs=1e-9)
        assert info["reward_contact"] == 0.0


def test_v5_has_105_observations_with_contact_forces_and_a_contact_cost():
    env, rows = _walk("v5")
    assert env.observation_space.shape == (105,)
    assert any(np.abs(obs[27:]).sum() > 0 for obs, *_ in rows)  # the feet touch the floor
    assert any(info["reward_contact"] < 0 for _, _, info, _ in rows)
    # The first 27 entries are v4's observation of the same state.
    v4 = make_env("ant", version="v4")
    v4.reset(seed=0)
    env.reset(seed=0)
    np.testing.assert_array_equal(v4.unwrapped._get_obs(), env.unwrapped._get_obs()[:27])


@pytest.mark.parametrize("version, survive", [("v4", 1.0), ("v5", 0.0)])
def test_healthy_reward_on_the_terminating_step(version, survive):
    env = make_env("ant", version=version)
    env.reset(seed=0)
    base = env.unwrapped
    qpos = base.init_qpos.copy()
    qpos[2] = 3.0  # torso far above the healthy range: the step terminates
    base.set_state(qpos, np.zeros(base.model.nv))
    _, reward, terminated, _, info = env.step(np.zeros(8, dtype=np.float32))
    assert terminated and info["reward_survive"] == survive
    assert reward == pytest.approx(info["x_velocity"] + survive + info["reward_contact"], abs=1e-9)


def test_the_config_chooses_the_version_and_rejects_unknown_ones():
    assert profile_config("smoke", robot="ant").env_kwargs()["version"] == "v4"
    assert "version" not in profile_config("smoke").env_kwargs()  # HalfCheetah has one version
    with pytest.raises(ValueError, match="ant_version"):
        profile_config("smoke", robot="ant", ant_version="v3")
    with pytest.raises(ValueError, match="unknown Ant version"):
        make_env("ant", version="v3")
