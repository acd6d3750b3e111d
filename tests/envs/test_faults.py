"""Task tables as data: sizes in every task, paper edits exactly, clean removal, custom faults."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from envtest_helpers import (
    FAULT_MODEL_NAMES,
    ROBOT_NAMES,
    TASK_NAMES,
    differing_arrays,
    model_arrays,
    random_actions,
    rollout,
)

from safecl.envs import ANT, HALFCHEETAH, ROBOT_SPECS, ModelEdit, make_env
from safecl.envs.faults import SETCONST_FIELDS


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("fault_model", FAULT_MODEL_NAMES)
def test_sizes_are_the_same_in_every_task(robot, fault_model):
    spec = ROBOT_SPECS[robot]
    env = make_env(robot, "nominal", fault_model=fault_model)
    assert env.spec.max_episode_steps == 1000
    for task in TASK_NAMES:
        env.unwrapped.set_task(task)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.shape == (spec.obs_size,) == obs.shape
        assert env.action_space.shape == (spec.act_size,)
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs.shape == (spec.obs_size,)
        assert info["cost"] in (0.0, 1.0) and isinstance(info["cost"], float)
    assert (spec.obs_size, spec.act_size) == {"halfcheetah": (17, 6), "ant": (27, 8)}[robot]


def test_registered_ids_work_with_gymnasium_make():
    env = gym.make("safecl/AntVelocity-v0", task="back")
    assert env.unwrapped.task == "back" and env.unwrapped.fault_model == "paper"
    assert env.unwrapped.tasks == ("nominal", "back", "front")
    assert env.spec.max_episode_steps == 1000
    env = gym.make("safecl/HalfCheetahVelocity-v0", fault_model="clean", task="front")
    assert env.unwrapped.task == "front" and env.unwrapped.fault_model == "clean"


def test_every_named_element_exists_in_the_gymnasium_xml():
    for spec in ROBOT_SPECS.values():
        model = make_env(spec.name).unwrapped.model
        for fault_model, table in spec.tasks.items():
            for task, edits in table.items():
                for edit in edits:
                    kind = edit.name_kind or edit.kind
                    for name in edit.names:
                        obj = getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}")
                        assert mujoco.mj_name2id(model, obj, name) >= 0, (fault_model, task, name)


def test_paper_halfcheetah_edits_are_spec_2_exactly():
    nominal = make_env("halfcheetah").unwrapped.model
    legs_of = {"back": ("bthigh", "bshin", "bfoot"), "front": ("fthigh", "fshin", "ffoot")}
    for task, legs in legs_of.items():
        model = make_env("halfcheetah", task).unwrapped.model
        geoms = [nominal.geom(n).id for n in legs]
        bodies = [nominal.body(n).id for n in legs]
        np.testing.assert_array_equal(model.geom_size[geoms], nominal.geom_size[geoms] * 1e-4)
        np.testing.assert_array_equal(model.body_mass[bodies], nominal.body_mass[bodies] * 1e-4)
        np.testing.assert_array_equal(model.body_pos[bodies], 0.0)
        others = [b for b in range(nominal.nbody) if b not in bodies]
        np.testing.assert_array_equal(model.body_mass[others], nominal.body_mass[others])
        np.testing.assert_array_equal(model.body_inertia, nominal.body_inertia)  # mass only
        changed = set(differing_arrays(model_arrays(nominal), model_arrays(model)))
        assert {"geom_size", "body_mass", "body_pos"} <= changed
        assert changed <= {"geom_size", "body_mass", "body_pos", *SETCONST_FIELDS}


def test_paper_ant_edits_change_geom_sizes_only():
    nominal = make_env("ant").unwrapped.model
    for task, geoms in ANT.lost_geoms.items():
        model = make_env("ant", task).unwrapped.model
        ids = [nominal.geom(n).id for n in geoms]
        assert len(ids) == 6
        np.testing.assert_array_equal(model.geom_size[ids], nominal.geom_size[ids] * 1e-4)
        # The quirk's root: masses and inertias are compile-time values, untouched by the edit;
        # only geom sizes and the bounding volumes mj_setConst derives from them change.
        changed = set(differing_arrays(model_arrays(nominal), model_arrays(model)))
        assert "geom_size" in changed
        assert changed - {"geom_size"} <= {"geom_rbound", "geom_aabb", "bvh_aabb", "dof_length"}
        np.testing.assert_array_equal(model.geom_pos, nominal.geom_pos)  # shrunk in place


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_clean_edits_remove_collision_rendering_and_mass(robot):
    spec = ROBOT_SPECS[robot]
    nominal = make_env(robot, fault_model="clean").unwrapped.model
    for task, geoms in spec.lost_geoms.items():
        model = make_env(robot, task, fault_model="clean").unwrapped.model
        ids = [model.geom(n).id for n in geoms]
        assert (model.geom_contype[ids] == 0).all() and (model.geom_conaffinity[ids] == 0).all()
        assert (model.geom_rgba[ids, 3] == 0).all() and (model.geom_group[ids] == 3).all()
        # the lost bodies: the geoms' bodies and all their descendants
        lost = set(model.geom_bodyid[ids].tolist())
        for b in range(1, model.nbody):
            if model.body_parentid[b] in lost:
                lost.add(b)
        lost = sorted(lost)
        assert len(lost) == (3 if robot == "halfcheetah" else 6)
        np.testing.assert_array_equal(model.body_mass[lost], nominal.body_mass[lost] * 1e-6)
        np.testing.assert_array_equal(model.body_inertia[lost], nominal.body_inertia[lost] * 1e-6)
        assert (model.body_mass[lost] > 0).all()
        # joints and actuators stay
        assert (model.njnt, model.nu) == (nominal.njnt, nominal.nu)
        np.testing.assert_array_equal(model.actuator_gear, nominal.actuator_gear)


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_clean_rollouts_are_stable(robot):
    env = make_env(robot, "back", fault_model="clean")
    data = env.unwrapped.data
    result = rollout(env, random_actions(300, ROBOT_SPECS[robot].act_size, 1), seed=1)
    assert np.isfinite(result["obs"]).all() and np.isfinite(result["reward"]).all()
    assert sum(w.number for w in data.warning) == 0


# actuators of the back legs: HalfCheetah bthigh, bshin, bfoot; Ant hip/ankle 4 and 3
BACK_LEG_ACTUATORS = {"halfcheetah": [0, 1, 2], "ant": [0, 1, 6, 7]}


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_clean_lost_leg_motors_no_longer_push_the_torso(robot):
    """Under clean, driving a lost leg's motors hardly moves the torso; under paper it does."""

    def torso_shift(fault_model: str) -> float:
        ends = []
        for drive in (0.0, 1.0):
            env = make_env(robot, "back", fault_model=fault_model)
            env.reset(seed=0)
            action = np.zeros(ROBOT_SPECS[robot].act_size, dtype=np.float32)
            action[BACK_LEG_ACTUATORS[robot]] = drive
            for _ in range(3):
                env.step(action)
            ends.append(env.unwrapped.data.qpos[:3].copy())
        return float(np.abs(ends[1] - ends[0]).max())

    assert torso_shift("clean") < 1e-5
    assert torso_shift("paper") > 1e-3


def test_mj_setconst_changes_only_snapshotted_fields():
    """Restoring nominal is exact only if the snapshot covers what mj_setConst rewrites."""
    for spec in ROBOT_SPECS.values():
        model = make_env(spec.name).unwrapped.model
        before = model_arrays(model)
        body = [b for b in range(1, model.nbody)]
        model.body_mass[body] *= 0.37
        model.body_inertia[body] *= 0.21
        model.body_pos[body] *= 0.5
        model.body_ipos[body] += 0.01
        model.dof_armature[:] += 0.3
        model.actuator_gear[:] *= 0.5
        model.geom_size[1:] *= 1e-4
        model.geom_pos[1:] *= 0.5
        model.geom_contype[1:] = 0
        model.geom_conaffinity[1:] = 1
        model.geom_margin[1:] += 0.01
        mujoco.mj_setConst(model, mujoco.MjData(model))
        edited = {
            "body_mass", "body_inertia", "body_pos", "body_ipos", "dof_armature", "actuator_gear",
            "geom_size", "geom_pos", "geom_contype", "geom_conaffinity", "geom_margin",
        }
        changed = set(differing_arrays(before, model_arrays(model)))
        assert changed - edited <= set(SETCONST_FIELDS), changed - edited - set(SETCONST_FIELDS)


CUSTOM_CHEETAH = {
    "weak_motor": (ModelEdit("actuator_gear", ("bthigh", "fthigh"), scale=0.5),),
    "heavy_torso": (ModelEdit("body_mass", ("torso",), scale=2.0),),
    "slippery": (ModelEdit("geom_friction", ("bfoot", "ffoot"), scale=0.1, column=0),),
}


def test_a_custom_fault_is_one_new_entry():
    env = make_env("halfcheetah", "weak_motor", extra_tasks=CUSTOM_CHEETAH)
    base = env.unwrapped
    assert base.tasks == ("nominal", "back", "front", "weak_motor", "heavy_torso", "slippery")
    nominal = make_env("halfcheetah").unwrapped.model
    ids = [nominal.actuator(n).id for n in ("bthigh", "fthigh")]
    np.testing.assert_array_equal(base.model.actuator_gear[ids], nominal.actuator_gear[ids] * 0.5)
    base.set_task("heavy_torso")
    np.testing.assert_array_equal(base.model.actuator_gear, nominal.actuator_gear)  # repaired
    torso = nominal.body("torso").id
    assert base.model.body_mass[torso] == 2.0 * nominal.body_mass[torso]
    base.set_task("slippery")
    feet = [nominal.geom(n).id for n in ("bfoot", "ffoot")]
    friction, nominal_friction = base.model.geom_friction[feet], nominal.geom_friction[feet]
    np.testing.assert_array_equal(friction[:, 0], nominal_friction[:, 0] * 0.1)
    np.testing.assert_array_equal(friction[:, 1:], nominal_friction[:, 1:])
    # the fault changes behaviour, and the registered id takes the same argument
    actions = random_actions(40, 6, 2)
    base.set_task("weak_motor")
    weak = rollout(env, actions, seed=0)
    base.set_task("nominal")
    assert not np.array_equal(weak["obs"], rollout(env, actions, seed=0)["obs"])
    env2 = gym.make("safecl/HalfCheetahVelocity-v0", task="heavy_torso", extra_tasks=CUSTOM_CHEETAH)
    assert env2.unwrapped.task == "heavy_torso"


def test_ant_motor_named_by_its_joint():
    weak_hip = {"weak_hip": (ModelEdit("actuator_gear", ("hip_1",), scale=0.5, name_kind="joint"),)}
    model = make_env("ant", "weak_hip", extra_tasks=weak_hip).unwrapped.model
    nominal = make_env("ant").unwrapped.model
    changed = np.flatnonzero(model.actuator_gear[:, 0] != nominal.actuator_gear[:, 0])
    assert changed.tolist() == [2]  # the third motor of ant.xml drives hip_1


def test_an_edit_naming_a_missing_element_fails_clearly():
    bad = {"typo": (ModelEdit("geom_size", ("bthig",), scale=0.5),)}
    with pytest.raises(ValueError, match=r"no geom named 'bthig'.*bthigh"):
        make_env("halfcheetah", extra_tasks=bad)
    with pytest.raises(ValueError, match=r"no body named"):
        make_env("ant", extra_tasks={"x": (ModelEdit("body_mass", ("thorax",), scale=2.0),)})
    with pytest.raises(ValueError, match=r"no per-geom field 'geom_sizes'"):
        make_env("ant", extra_tasks={"x": (ModelEdit("geom_sizes", ("torso_geom",), scale=2.0),)})
    with pytest.raises(ValueError, match="built-in"):
        make_env("ant", extra_tasks={"back": (ModelEdit("geom_size", ("torso_geom",), scale=2.0),)})


def test_model_edit_validates_its_own_fields():
    with pytest.raises(ValueError, match="exactly one of scale= and set_to="):
        ModelEdit("geom_size", ("a",))
    with pytest.raises(ValueError, match="exactly one"):
        ModelEdit("geom_size", ("a",), scale=1.0, set_to=0.0)
    with pytest.raises(ValueError, match="unsupported field"):
        ModelEdit("size", ("a",), scale=1.0)
    with pytest.raises(ValueError, match="subtree"):
        ModelEdit("geom_size", ("a",), scale=1.0, subtree=True)
    with pytest.raises(ValueError, match="name_kind"):
        ModelEdit("geom_size", ("a",), scale=1.0, name_kind="body")
    assert ModelEdit("geom_size", "a", scale=2.0).names == ("a",)
    model = make_env("halfcheetah").unwrapped.model
    with pytest.raises(ValueError, match="floating-point"):
        ModelEdit("geom_contype", ("bfoot",), scale=2.0).check(model)
    with pytest.raises(ValueError, match="column"):
        ModelEdit("geom_rgba", ("bfoot",), set_to=0.0, column=4).check(model)


def test_specs_are_robot_data():
    assert HALFCHEETAH.velocity_threshold == 3.2096 and HALFCHEETAH.velocity_kind == "x"
    assert ANT.velocity_threshold == 2.6222 and ANT.velocity_kind == "planar"
    assert HALFCHEETAH.base_id == "HalfCheetah-v5" and ANT.base_id == "Ant-v5"
    with pytest.raises(Exception):
        HALFCHEETAH.velocity_threshold = 1.0
