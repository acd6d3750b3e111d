"""Who touches the floor: lost legs under ``clean`` never do; the Ant quirk under ``paper`` does.

Each test runs 300 random steps with a fixed seed and counts, at every step, the contacts in
``data.contact`` between the floor and the geoms of a leg.
"""

from __future__ import annotations

import pytest
from envtest_helpers import ROBOT_NAMES, any_contacts, floor_contacts, random_actions

from safecl.envs import ROBOT_SPECS, make_env

STEPS = 300

# geoms that touch the floor in a nominal gait: the cheetah's feet, the Ant's ankles
NOMINAL_FEET = {
    "halfcheetah": {"back": ("bfoot",), "front": ("ffoot",)},
    "ant": {
        "back": ("third_ankle_geom", "fourth_ankle_geom"),
        "front": ("left_ankle_geom", "right_ankle_geom"),
    },
}


def _count(robot: str, task: str, fault_model: str, geom_names, *, any_partner=False) -> int:
    env = make_env(robot, task, fault_model=fault_model)
    base = env.unwrapped
    ids = {base.model.geom(n).id for n in geom_names}
    env.reset(seed=0)
    total = 0
    for action in random_actions(STEPS, ROBOT_SPECS[robot].act_size, seed=0):
        _, _, terminated, truncated, _ = env.step(action)
        if any_partner:
            total += any_contacts(base.data, ids)
        else:
            total += floor_contacts(base.model, base.data, ids)
        if terminated or truncated:
            env.reset()
    return total


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("task", ["back", "front"])
def test_nominal_feet_touch_the_floor(robot, task):
    assert _count(robot, "nominal", "clean", NOMINAL_FEET[robot][task]) > 0


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("task", ["back", "front"])
def test_clean_lost_legs_touch_nothing(robot, task):
    lost = ROBOT_SPECS[robot].lost_geoms[task]
    assert _count(robot, task, "clean", lost, any_partner=True) == 0


@pytest.mark.parametrize("task", ["back", "front"])
def test_paper_halfcheetah_lost_leg_folds_into_the_torso(task):
    lost = ROBOT_SPECS["halfcheetah"].lost_geoms[task]
    assert _count("halfcheetah", task, "paper", lost) == 0


@pytest.mark.parametrize("task", ["back", "front"])
def test_paper_ant_quirk_lost_ankles_still_touch_the_floor(task):
    """Spec §2's finding: shrinking the capsules leaves them in place, so the 'lost' ankles walk.

    The tiny geoms stay where the ankles were, keep their mass and their motors, and make contact
    with the floor (about 70-100 contacts over these 300 steps).
    """
    lost = ROBOT_SPECS["ant"].lost_geoms[task]
    ankles = [g for g in lost if "ankle" in g]
    assert len(ankles) == 2
    assert _count("ant", task, "paper", ankles) > 20
