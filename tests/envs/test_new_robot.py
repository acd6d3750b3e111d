"""The README's recipe for a new robot, followed: one RobotSpec, registered, then trained,
rendered and labelled at the smoke scale; and the facts the spec took over from other modules
(label, camera) unchanged for the study's two robots."""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd
import pytest

from safecl import metrics as M
from safecl import study
from safecl.config import TrainConfig, observation_action_sizes, profile_config
from safecl.envs import (
    ANT,
    HALFCHEETAH,
    ROBOT_SPECS,
    Camera,
    ModelEdit,
    RobotSpec,
    clean_leg_loss,
    make_env,
    make_vec_env,
    register_robot,
    render_task,
    unregister_robot,
)

# Step 1 of the recipe: the robot as one RobotSpec. It is HalfCheetah's model (so the class of
# safecl.envs.velocity serves it) with a lower speed limit and one task of its own, the back foot
# lost; its label and camera are its own.
FOOT = ("bfoot",)
SLOW_CHEETAH = RobotSpec(
    name="slowcheetah",
    base_id="HalfCheetah-v5",
    env_id="safecl/SlowCheetahVelocity-v0",
    entry_point="safecl.envs.velocity:HalfCheetahVelocityEnv",
    velocity_threshold=0.5,
    velocity_kind="x",
    obs_size=17,
    act_size=6,
    max_episode_steps=1000,
    lost_geoms={"foot": FOOT},
    tasks={
        "paper": {"nominal": (), "foot": (ModelEdit("geom_size", FOOT, scale=1e-4),)},
        "clean": {"nominal": (), "foot": clean_leg_loss(FOOT)},
    },
    label="Slow cheetah",
    camera=Camera(distance=4.0, azimuth=60.0, elevation=-25.0, shadows=True),
)


@pytest.fixture
def slow_cheetah():
    """Step 2: registered, as the module that declares it would at its end (taken out again
    afterwards, so that the other tests see the study's robots only)."""
    register_robot(SLOW_CHEETAH)
    try:
        yield SLOW_CHEETAH
    finally:
        unregister_robot(SLOW_CHEETAH.name)
    assert tuple(ROBOT_SPECS) == study.ROBOTS == study.robot_names()


def test_the_study_robots_keep_their_labels_and_cameras():
    """The facts moved into the specs: what render.py and labels.py held before."""
    assert (HALFCHEETAH.label, ANT.label) == ("HalfCheetah", "Ant")
    assert dict(M.ROBOT_LABELS) == {"halfcheetah": "HalfCheetah", "ant": "Ant"}
    assert HALFCHEETAH.camera == Camera(distance=3.0, azimuth=90.0, elevation=-15.0, shadows=False)
    assert ANT.camera == Camera(distance=3.2, azimuth=135.0, elevation=-35.0, shadows=True)
    assert RobotSpec(**{**_fields(SLOW_CHEETAH), "label": ""}).label == "HalfCheetah"  # the default


def _fields(spec: RobotSpec) -> dict:
    return {name: getattr(spec, name) for name in spec.__dataclass_fields__}


def test_a_registered_robot_is_known_to_the_config_the_environments_and_the_labels(slow_cheetah):
    assert study.robot_names() == (*study.ROBOTS, "slowcheetah")
    assert M.ROBOT_LABELS["slowcheetah"] == "Slow cheetah"
    assert observation_action_sizes("slowcheetah") == (17, 6)
    cfg = profile_config("smoke", robot="slowcheetah", tasks=("nominal", "foot"))
    assert cfg.robot == "slowcheetah"
    with pytest.raises(ValueError, match="unknown task 'back'"):
        cfg.replace(tasks=("nominal", "back"))  # its tasks, not HalfCheetah's
    env = make_env("slowcheetah", "foot")
    try:
        base = env.unwrapped
        assert base.robot is slow_cheetah and base.tasks == ("nominal", "foot")
        assert base.model.geom("bfoot").size[0] < 1e-3 < base.model.geom("fshin").size[0]
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        costs, fast_steps = 0.0, 0
        for _ in range(60):
            _, _, _, _, info = env.step(rng.uniform(-1, 1, 6))
            assert info["cost"] == float(info["x_velocity"] > 0.5)  # its own speed limit
            costs += info["cost"]
            fast_steps += info["x_velocity"] > HALFCHEETAH.velocity_threshold
        assert costs > fast_steps  # steps between 0.5 and 3.2 m/s cost here, not on HalfCheetah
    finally:
        env.close()
    unregister_robot("slowcheetah")
    with pytest.raises(ValueError, match="unknown robot 'slowcheetah'"):
        TrainConfig(robot="slowcheetah")
    register_robot(SLOW_CHEETAH)


def test_registering_refuses_a_clash_and_keeps_the_study_robots(slow_cheetah):
    assert register_robot(SLOW_CHEETAH) is SLOW_CHEETAH  # again: nothing changes
    other = RobotSpec(**{**_fields(SLOW_CHEETAH), "velocity_threshold": 0.7})
    with pytest.raises(ValueError, match="registered already"):
        register_robot(other)
    with pytest.raises(ValueError, match="env id .* robot 'slowcheetah'"):
        register_robot(RobotSpec(**{**_fields(SLOW_CHEETAH), "name": "slowcheetah2"}))
    with pytest.raises(ValueError, match="registered with Gymnasium"):
        register_robot(RobotSpec(**{**_fields(SLOW_CHEETAH), "name": "slowcheetah2",
                                    "env_id": "HalfCheetah-v5"}))
    with pytest.raises(ValueError, match="study's robots"):
        unregister_robot("ant")
    with pytest.raises(ValueError, match=r"\[a-z\]"):
        RobotSpec(**{**_fields(SLOW_CHEETAH), "name": "Slow-Cheetah"})


def test_a_registered_robot_trains_renders_and_steps_in_spawned_workers(
        slow_cheetah, tmp_path, monkeypatch, capsys):
    """Step 3: trained at the smoke scale by the command, which imports the module registering
    it ($SAFECL_IMPORT), one epoch per task; its still from its own camera; and in worker
    processes, which receive the spec and register it, the same steps as in this one."""
    from safecl.cli import main

    (tmp_path / "my_robots.py").write_text(
        "from safecl.envs import register_robot\n"
        "from test_new_robot import SLOW_CHEETAH\n"
        "register_robot(SLOW_CHEETAH)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("SAFECL_IMPORT", "my_robots")
    monkeypatch.delitem(sys.modules, "my_robots", raising=False)
    unregister_robot("slowcheetah")  # the command's import registers it
    out = tmp_path / "run"
    assert main(["train", "--robot", "slowcheetah", "--algo", "ppo", "--profile", "smoke",
                 "--out", str(out), "--no-progress", "--set", "tasks=nominal,foot",
                 "--set", "steps_per_task=400"]) == 0
    assert "finished after 2/2 epochs" in capsys.readouterr().out
    log = pd.read_csv(out / "progress.csv")
    assert log["Task/Name"].tolist() == ["nominal", "foot"]
    assert log["Eval/foot/EpRet"].notna().iloc[-1]
    # a process that never ran the command (a grid's worker): the config imports the module
    unregister_robot("slowcheetah")
    del sys.modules["my_robots"]
    assert TrainConfig(robot="slowcheetah", tasks=("foot",)).robot == "slowcheetah"
    assert ROBOT_SPECS["slowcheetah"] == slow_cheetah

    nominal = render_task("slowcheetah", "nominal", width=64, height=48)
    cheetah = render_task("halfcheetah", "nominal", width=64, height=48)
    assert nominal.shape == (48, 64, 3) and nominal.std() > 20
    assert np.abs(nominal.astype(int) - cheetah.astype(int)).mean() > 1  # another camera

    actions = np.random.default_rng(1).uniform(-1, 1, (5, 2, 6))
    runs = []
    for processes in (None, 2):
        envs = make_vec_env("slowcheetah", 2, seed=3, task="foot", processes=processes)
        try:
            envs.reset(seed=3)
            runs.append([envs.step(a)[0] for a in actions])
        finally:
            envs.close()
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))
