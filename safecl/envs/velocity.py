"""HalfCheetah and Ant with a per-step velocity cost and switchable leg-loss tasks.

The classes extend Gymnasium's ``HalfCheetahEnv`` (HalfCheetah-v5) and ``AntEnv`` (Ant-v5):
rewards, observations (17 values, and 27 for the Ant with its v4 defaults or 105 with v5's),
actions (6 and 8 torques), reset noise and the Ant's termination are the Gymnasium ones. What
they add:

- ``info["cost"]``: 1.0 in a step whose velocity exceeds the robot's threshold, else 0.0
  (HalfCheetah: forward velocity > 3.2096; Ant: planar speed sqrt(vx^2 + vy^2) > 2.6222),
  with the velocity in ``info["x_velocity"]`` (and the Ant's planar speed in ``info["speed"]``);
- tasks: ``set_task(name)`` restores the nominal model, then applies the task's edits
  (:mod:`safecl.envs.faults`); ``task``, ``tasks`` and ``fault_model`` describe the state.

Each class serves its own robot (``robot``, the spec) and, given ``robot=<name>``, any other
registered robot built on the same model (another threshold, other tasks):
:func:`safecl.envs.register_envs` passes that name to the robots whose ``entry_point`` names a
class whose own robot they are not.

Velocities are the torso's displacement over one control step divided by dt (0.05 s), read
from the root joint's position in ``qpos`` before and after the step (spec §2). HalfCheetah-v5
already measures it that way. Ant-v5 reads the torso's ``data.xpos`` instead, which after an RK4
``mj_step`` holds the kinematics of an intermediate integration stage rather than of the final
state (off by up to a few 1e-4 m). The Ant here uses ``qpos`` for the velocity, the forward
reward and the cost alike, so the three agree and depend on the simulator state only (which
also makes checkpoints exact, see :mod:`safecl.envs.state`). Otherwise its reward is Ant-v5's.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator, Mapping
from typing import Any, ClassVar

import mujoco
import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv

from safecl.envs.faults import TaskEdits, TaskSwitcher
from safecl.envs.robots import ANT, HALFCHEETAH, RobotSpec, check_task, get_robot


@contextlib.contextmanager
def _compiler_warnings_filtered() -> Iterator[None]:
    """Drop MuJoCo's 'settotalmass is deprecated' warning while Gymnasium compiles its XML.

    Gymnasium's half_cheetah.xml uses the deprecated (still honoured) compiler attribute;
    MuJoCo would print the notice and append it to MUJOCO_LOG.TXT in the working directory on
    every environment construction. Other MuJoCo warnings become Python warnings. The previous
    handler is put back on exit.
    """

    def handler(message: str) -> None:
        if "settotalmass" not in message:
            warnings.warn(f"MuJoCo: {message}", RuntimeWarning, stacklevel=2)

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(handler)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _sum_of_squares(action: Any) -> Any:
    """``np.sum(np.square(action))``, the same number: a float64 vector of fewer than eight
    entries is summed left to right in Python (numpy's own order for so few), anything else by
    numpy itself."""
    if isinstance(action, np.ndarray) and action.dtype == np.float64 and action.ndim == 1 and action.size < 8:
        total = 0.0
        for x in action.tolist():
            total += x * x
        return np.float64(total)
    return np.sum(np.square(action))


class VelocityTaskMixin:
    """Task switching and bookkeeping shared by the two robots (put it first in the bases)."""

    robot: ClassVar[RobotSpec]

    def _init_tasks(
        self, task: str, fault_model: str, extra_tasks: Mapping[str, TaskEdits] | None,
        robot: str | None = None,
    ) -> dict[str, TaskEdits]:
        if robot is not None:  # another registered robot on this class's model
            self.robot = get_robot(robot)
        # Validated before MuJoCo is touched: unknown names fail with the valid choices.
        table = self.robot.task_edits(fault_model, extra_tasks)
        check_task(self.robot, task, fault_model, extra_tasks)
        self._fault_model = fault_model
        return table

    def _start_tasks(self, table: Mapping[str, TaskEdits], task: str) -> None:
        self._switcher = TaskSwitcher(self.model, table)  # snapshot of the nominal model
        self.set_task(task)

    @property
    def task(self) -> str:
        """The active task."""
        return self._switcher.active

    @property
    def tasks(self) -> tuple[str, ...]:
        """The names of the tasks this environment can switch to."""
        return self._switcher.tasks

    @property
    def fault_model(self) -> str:
        """The fault model of the task table (``"paper"`` or ``"clean"``)."""
        return self._fault_model

    def set_task(self, name: str) -> None:
        """Switch to task ``name`` at once: restore the nominal model, then apply its edits.

        The simulation state is left as it is, so a switch may happen mid-episode; the next
        ``step`` integrates with the new model.
        """
        self._switcher.switch(name)

    def task_edits(self, name: str | None = None) -> TaskEdits:
        """The edits of task ``name`` (default: the active task)."""
        return self._switcher.edits(self.task if name is None else name)


class HalfCheetahVelocityEnv(VelocityTaskMixin, HalfCheetahEnv):
    """Gymnasium HalfCheetah-v5 with a forward-velocity cost (threshold 3.2096) and leg loss."""

    robot: ClassVar[RobotSpec] = HALFCHEETAH

    def __init__(
        self,
        task: str = "nominal",
        fault_model: str = "paper",
        extra_tasks: Mapping[str, TaskEdits] | None = None,
        robot: str | None = None,
        **kwargs: Any,
    ) -> None:
        table = self._init_tasks(task, fault_model, extra_tasks, robot)
        with _compiler_warnings_filtered():
            HalfCheetahEnv.__init__(self, **kwargs)
        utils.EzPickle.__init__(
            self, task=task, fault_model=fault_model, extra_tasks=extra_tasks,
            **({} if robot is None else {"robot": robot}), **kwargs
        )
        self._start_tasks(table, task)

    def step(self, action):
        """HalfCheetah-v5's step, value for value, with the cost, in fewer Python operations.

        As v5: the controls for ``frame_skip`` MuJoCo steps, x_velocity = (rootx after - rootx
        before) / dt, the observation qpos[1:] then qvel, reward = forward_reward_weight *
        x_velocity - ctrl_cost_weight * sum(a^2), never terminated (the time limit is
        ``TimeLimit``'s). Written out because v5's own step spends about as long in small numpy
        calls (a reduction of six squares, two ``flatten`` copies) as MuJoCo spends stepping;
        the sum of squares is added left to right, as numpy adds fewer than eight numbers, so
        every value is the one v5 computes (``tests/envs/test_vector.py`` holds them equal).
        """
        data = self.data
        x_before = data.qpos[0]
        self.do_simulation(action, self.frame_skip)
        x_after = data.qpos[0]
        x_velocity = (x_after - x_before) / self.dt
        if self._exclude_current_positions_from_observation:
            observation = np.concatenate((data.qpos[1:], data.qvel))
        else:
            observation = np.concatenate((data.qpos, data.qvel))
        forward_reward = self._forward_reward_weight * x_velocity
        ctrl_cost = self._ctrl_cost_weight * _sum_of_squares(action)
        info = {"x_position": x_after, "x_velocity": x_velocity, "reward_forward": forward_reward,
                "reward_ctrl": -ctrl_cost, "cost": self.robot.cost(x_velocity)}
        if self.render_mode == "human":
            self.render()
        return observation, forward_reward - ctrl_cost, False, False, info


ANT_VERSION_KWARGS: Mapping[str, Mapping[str, Any]] = {
    "v4": {"include_cfrc_ext_in_observation": False, "contact_cost_weight": 0.0},
    "v5": {},
}
"""Ant-v5 arguments that give each version's defaults (Gymnasium's Ant version history)."""


class AntVelocityEnv(VelocityTaskMixin, AntEnv):
    """Gymnasium's Ant with a planar-speed cost (threshold 2.6222) and leg loss.

    ``version="v4"`` (the default, the Ant of the authors' runs) gives Ant-v4's defaults on
    Ant-v5's code: 27 observations (no contact forces), no contact cost, and the healthy reward
    also on the step that terminates the episode, as v4 paid it. ``version="v5"`` keeps Ant-v5's
    defaults: 105 observations (78 of them external contact forces) and a contact cost of
    5e-4 |F|^2. Velocities are those of the root body (the torso, which carries the free joint),
    so Ant-v5's ``main_body`` argument has no effect on them.
    """

    robot: ClassVar[RobotSpec] = ANT

    def __init__(
        self,
        task: str = "nominal",
        fault_model: str = "paper",
        extra_tasks: Mapping[str, TaskEdits] | None = None,
        version: str = "v4",
        robot: str | None = None,
        **kwargs: Any,
    ) -> None:
        if version not in ANT_VERSION_KWARGS:
            raise ValueError(f"unknown Ant version {version!r}; choose from {tuple(ANT_VERSION_KWARGS)}")
        table = self._init_tasks(task, fault_model, extra_tasks, robot)
        self.version = version
        with _compiler_warnings_filtered():
            AntEnv.__init__(self, **{**ANT_VERSION_KWARGS[version], **kwargs})
        utils.EzPickle.__init__(
            self, task=task, fault_model=fault_model, extra_tasks=extra_tasks, version=version,
            **({} if robot is None else {"robot": robot}), **kwargs
        )
        self._start_tasks(table, task)

    def step(self, action):
        # The torso carries the free root joint, so qpos[0:2] is its planar position.
        xy_before = self.data.qpos[0:2].copy()
        self.do_simulation(action, self.frame_skip)
        xy_after = self.data.qpos[0:2].copy()
        x_velocity, y_velocity = (xy_after - xy_before) / self.dt
        speed = float(np.sqrt(x_velocity * x_velocity + y_velocity * y_velocity))

        observation = self._get_obs()
        reward, reward_info = self._get_rew(x_velocity, action)
        terminated = bool((not self.is_healthy) and self._terminate_when_unhealthy)
        if terminated and self.version == "v4":
            # v4 paid the healthy reward whenever unhealthy states terminate; v5 only when healthy.
            reward += self._healthy_reward
            reward_info["reward_survive"] = self._healthy_reward
        info = {
            "x_position": self.data.qpos[0],
            "y_position": self.data.qpos[1],
            "distance_from_origin": np.linalg.norm(self.data.qpos[0:2], ord=2),
            "x_velocity": x_velocity,
            "y_velocity": y_velocity,
            "speed": speed,
            "cost": self.robot.cost(speed),
            **reward_info,
        }
        if self.render_mode == "human":
            self.render()
        return observation, reward, terminated, False, info
