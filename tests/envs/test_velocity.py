"""The written-out HalfCheetah step (:meth:`HalfCheetahVelocityEnv.step
<safecl.envs.velocity.HalfCheetahVelocityEnv.step>`) against Gymnasium's HalfCheetah-v5 step.

Two copies of one environment, stepped on the same actions, one through the class's step and one
through v5's own (``HalfCheetahEnv.step``, plus the cost the class adds) must agree bit for bit
in every observation, reward, flag, info value and simulator state, on every task (the faults
edit the model the step runs) and for actions beyond the control range, as the trainer sends
them (unclipped).
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv

from safecl.envs import make_env
from safecl.envs.velocity import _sum_of_squares


def _v5_step(env, action):
    obs, reward, terminated, truncated, info = HalfCheetahEnv.step(env, action)
    info["cost"] = env.robot.cost(info["x_velocity"])
    return obs, reward, terminated, truncated, info


@pytest.mark.parametrize("task", ["nominal", "back", "front"])
def test_the_halfcheetah_step_is_v5s_step_value_for_value(task):
    ours, theirs = (make_env("halfcheetah", task=task).unwrapped for _ in range(2))
    ours.reset(seed=3)
    theirs.reset(seed=3)
    rng = np.random.default_rng(7)
    for _ in range(300):
        action = rng.normal(0.0, 1.5, size=6)  # float64, beyond [-1, 1] at times
        a, b = ours.step(action), _v5_step(theirs, action.copy())
        assert np.array_equal(a[0], b[0]) and a[0].dtype == b[0].dtype
        assert a[1] == b[1] and type(a[1]) is type(b[1]) and a[2:4] == b[2:4]
        assert a[4] == b[4] and list(a[4]) == list(b[4])
    assert np.array_equal(ours.data.qpos, theirs.data.qpos) and np.array_equal(ours.data.qvel, theirs.data.qvel)


def test_the_sum_of_squares_is_numpys_for_every_dtype_and_size():
    rng = np.random.default_rng(0)
    for size in (1, 6, 7, 8, 17):
        for dtype in (np.float64, np.float32):
            for _ in range(500):
                a = (rng.normal(size=size) * rng.uniform(1e-3, 1e3)).astype(dtype)
                ours, theirs = _sum_of_squares(a), np.sum(np.square(a))
                assert ours == theirs and type(ours) is type(theirs)
    assert _sum_of_squares(np.zeros(6)) == 0.0
