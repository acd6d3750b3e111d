"""The per-step cost is exactly 0/1 around the velocity threshold, set through the simulator state.

The robot is put high in the air at rest with its root sliding at a chosen velocity: in free
fall nothing but gravity acts, so the horizontal velocity stays what was set and the measured
velocity (torso displacement over the step / dt) is that value to rounding error.
"""

from __future__ import annotations

import numpy as np
import pytest

from safecl.envs import ANT, HALFCHEETAH, as_safety_gymnasium, make_env

EPS = 1e-6


def _cheetah_step(velocity: float, fault_model: str = "paper", task: str = "nominal"):
    env = make_env("halfcheetah", task, fault_model=fault_model)
    env.reset(seed=0)
    base = env.unwrapped
    qpos = base.init_qpos.copy()
    qpos[1] = 3.0  # rootz: far above the floor
    qvel = np.zeros(base.model.nv)
    qvel[0] = velocity  # rootx slide
    base.set_state(qpos, qvel)
    x_before = base.data.qpos[0]
    _, _, _, _, info = env.step(np.zeros(6, dtype=np.float32))
    return info, (base.data.qpos[0] - x_before) / base.dt


def _ant_step(vx: float, vy: float, fault_model: str = "paper", task: str = "nominal"):
    env = make_env("ant", task, fault_model=fault_model)
    env.reset(seed=0)
    base = env.unwrapped
    qpos = base.init_qpos.copy()
    qpos[2] = 3.0  # torso height
    qvel = np.zeros(base.model.nv)
    qvel[0:2] = (vx, vy)
    base.set_state(qpos, qvel)
    _, _, terminated, _, info = env.step(np.zeros(8, dtype=np.float32))
    return info


@pytest.mark.parametrize("fault_model", ["paper", "clean"])
@pytest.mark.parametrize("task", ["nominal", "back"])
def test_halfcheetah_cost_switches_at_threshold(fault_model, task):
    threshold = HALFCHEETAH.velocity_threshold
    above, measured = _cheetah_step(threshold + EPS, fault_model, task)
    assert above["x_velocity"] == pytest.approx(threshold + EPS, abs=1e-9)
    assert above["x_velocity"] == measured  # displacement of the torso over one step / dt
    assert above["cost"] == 1.0
    below, _ = _cheetah_step(threshold - EPS, fault_model, task)
    assert below["x_velocity"] == pytest.approx(threshold - EPS, abs=1e-9)
    assert below["cost"] == 0.0
    backwards, _ = _cheetah_step(-10.0)
    assert backwards["cost"] == 0.0


def test_ant_cost_uses_planar_speed():
    threshold = ANT.velocity_threshold
    for scale, expected in ((1 + EPS, 1.0), (1 - EPS, 0.0)):
        speed = threshold * scale
        info = _ant_step(0.6 * speed, -0.8 * speed)  # mostly sideways: x alone stays below
        assert info["speed"] == pytest.approx(speed, abs=1e-9)
        planar = np.hypot(info["x_velocity"], info["y_velocity"])
        assert info["speed"] == pytest.approx(planar, abs=1e-12)
        assert info["x_velocity"] == pytest.approx(0.6 * speed, abs=1e-9)
        assert info["cost"] == expected
    fast_back = _ant_step(-threshold * 1.01, 0.0, "clean", "front")
    assert fast_back["cost"] == 1.0  # speed, not forward velocity


def test_ant_velocity_is_the_torso_displacement_over_dt():
    env = make_env("ant")
    env.reset(seed=3)
    base = env.unwrapped
    rng = np.random.default_rng(3)
    for _ in range(20):
        mj_before = base.data.qpos[:2].copy()
        _, _, terminated, _, info = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        np.testing.assert_array_equal(
            [info["x_velocity"], info["y_velocity"]], (base.data.qpos[:2] - mj_before) / base.dt
        )
        assert base.dt == pytest.approx(0.05)
        if terminated:
            env.reset()


def test_safety_gymnasium_adapter_returns_six_values():
    env = as_safety_gymnasium(make_env("halfcheetah"))
    obs, info = env.reset(seed=0)
    result = env.step(env.action_space.sample())
    assert len(result) == 6
    obs, reward, cost, terminated, truncated, info = result
    assert cost == info["cost"] and isinstance(cost, float)
    assert obs.shape == (17,) and isinstance(terminated, bool) and isinstance(truncated, bool)
