"""Collecting one epoch of on-policy experience: the acting policy, the env steps, the buffer.

:class:`Collector` steps the training vector env ``steps_per_env`` times through the agent's
acting policy (:meth:`~safecl.agents.base.Agent.acting_policy`, the plain modules or the fused
fast variant) and fills a :class:`~safecl.agents.buffer.RolloutBuffer`:

- observations are normalised by a running mean and std, updated with each step's observations
  before they are normalised, and clipped to ``obs_clip``;
- actions are mapped onto the env's bounds without clipping (:func:`scale_action`);
- the cost of each step is ``info["cost"]``, which the vector envs of :mod:`safecl.envs.vector`
  guarantee for every env, the last step of an episode included (Gymnasium's SAME_STEP
  autoreset would otherwise report the reset's info there);
- time-limit bootstrapping: the critics' values of the true next states are stored, from
  ``info["final_obs"]`` where an episode ended, and masked where it terminated; the buffer cuts
  GAE at episode ends and at the epoch's end (spec §3; Schulman et al. 2016, GAE);
- the rewards the agent learns from are shaped by its hook (Safe EWC's r - beta * c).

:class:`EpisodeTracker` keeps the running sums of the episodes in progress and the window of the
last finished ones, from which the ``Metrics/`` and ``Episodes/`` columns are computed as SafePO
logs them.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from safecl import columns as C
from safecl.agents.base import Agent
from safecl.agents.buffer import RolloutBatch, RolloutBuffer
from safecl.agents.networks import ActingStep
from safecl.agents.normalization import RunningMeanStd
from safecl.config import TrainConfig


@dataclass
class EpisodeTracker:
    """Running sums of the episodes in progress and the window of recent finished episodes.

    ``Metrics/EpRet`` etc. are means over the last ``window`` finished episodes, as SafePO logs
    them; each finished episode remembers the task visit it belongs to, so ``Metrics/WindowPure``
    can say whether the window holds only episodes of the current visit.
    """

    num_envs: int
    window: int
    ret: np.ndarray = field(init=False)
    shaped: np.ndarray = field(init=False)
    cost: np.ndarray = field(init=False)
    length: np.ndarray = field(init=False)
    recent: deque = field(init=False)
    finished_this_epoch: list = field(default_factory=list)
    windows_at_ends: list = field(default_factory=list)
    """(window mean return, window mean cost) right after each episode end of this epoch."""

    def __post_init__(self) -> None:
        self.ret = np.zeros(self.num_envs)
        self.shaped = np.zeros(self.num_envs)
        self.cost = np.zeros(self.num_envs)
        self.length = np.zeros(self.num_envs, dtype=np.int64)
        self.recent = deque(maxlen=self.window)

    def discard_in_progress(self) -> None:
        """Envs were reset (task switch): episodes in progress are dropped, not counted."""
        for arr in (self.ret, self.shaped, self.cost, self.length):
            arr[...] = 0

    def start_epoch(self) -> None:
        """Forget the previous epoch's finished episodes (the window of recent ones stays)."""
        self.finished_this_epoch = []
        self.windows_at_ends = []

    def step(self, reward: np.ndarray, shaped: np.ndarray, cost: np.ndarray, done: np.ndarray,
             visit_id: int) -> None:
        """Add one step of every env; an env whose episode ended (``done``) files it under
        ``visit_id`` and starts its next episode from zero."""
        self.ret += reward
        self.shaped += shaped
        self.cost += cost
        self.length += 1
        for i in np.flatnonzero(done):
            episode = (float(self.ret[i]), float(self.shaped[i]), float(self.cost[i]),
                       int(self.length[i]), visit_id)
            self.recent.append(episode)
            self.finished_this_epoch.append(episode)
            self.windows_at_ends.append((float(np.mean([e[0] for e in self.recent])),
                                         float(np.mean([e[2] for e in self.recent]))))
            self.ret[i] = self.shaped[i] = self.cost[i] = 0.0
            self.length[i] = 0

    def window_means(self, visit_id: int) -> dict[str, float]:
        """SafePO's ``Metrics/Ep*`` columns: means over the window, NaN before any episode ends."""
        if not self.recent:
            nan = float("nan")
            return {C.RETURN: nan, C.COST: nan, C.EP_LEN: nan,
                    C.RETURN_SHAPED: nan, C.WINDOW_PURE: 0.0}
        arr = np.array([e[:4] for e in self.recent], dtype=np.float64)
        pure = len(self.recent) == self.window and all(e[4] == visit_id for e in self.recent)
        return {
            C.RETURN: arr[:, 0].mean(),
            C.COST: arr[:, 2].mean(),
            C.EP_LEN: arr[:, 3].mean(),
            C.RETURN_SHAPED: arr[:, 1].mean(),
            C.WINDOW_PURE: float(pure),
        }

    def epoch_means(self) -> dict[str, float]:
        """Means over this epoch's finished episodes, and SafePO's way of logging EpRet/EpCost.

        SafePO (the authors' code) stores the window mean at every episode end and logs the
        mean of those stored values over the epoch: ``Metrics/EpRetSafePO`` and
        ``Metrics/EpCostSafePO``, the columns to set beside the authors' ``Metrics/EpRet`` and
        ``Metrics/EpCost``. They lag ``Metrics/EpRet`` (the window at the epoch's end) by about
        half an epoch. NaN in an epoch where no episode ended.
        """
        eps = self.finished_this_epoch
        ends = np.array(self.windows_at_ends, dtype=np.float64).reshape(-1, 2)
        nan = float("nan")
        return {
            C.EPISODES_FINISHED: float(len(eps)),
            C.EPISODES_RETURN: float(np.mean([e[0] for e in eps])) if eps else nan,
            C.EPISODES_COST: float(np.mean([e[2] for e in eps])) if eps else nan,
            C.RETURN_SAFEPO: float(ends[:, 0].mean()) if len(ends) else nan,
            C.COST_SAFEPO: float(ends[:, 1].mean()) if len(ends) else nan,
        }

    def state_dict(self) -> dict:
        """The tracker as plain lists, for the checkpoint (the epoch's own lists restart anyway)."""
        return {"ret": self.ret.tolist(), "shaped": self.shaped.tolist(), "cost": self.cost.tolist(),
                "length": self.length.tolist(), "recent": [list(e) for e in self.recent]}

    def load_state_dict(self, state: dict) -> None:
        self.ret = np.array(state["ret"], dtype=np.float64)
        self.shaped = np.array(state["shaped"], dtype=np.float64)
        self.cost = np.array(state["cost"], dtype=np.float64)
        self.length = np.array(state["length"], dtype=np.int64)
        self.recent = deque((tuple(e) for e in state["recent"]), maxlen=self.window)


def scale_action(action: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Map a policy action from [-1, 1] affinely onto the env's bounds, without clipping.

    This is SafePO's action rescaling, and like the authors' runs it does not clip: MuJoCo clamps
    each control to its range inside the physics, while the reward's control cost sees the
    sampled action. (The published random-policy returns, about -639 on HalfCheetah and -244 over
    ~80 steps on the Ant, match an unclipped control cost; a clipped one gives about -370.)
    """
    return low + (action.astype(np.float64) + 1.0) * 0.5 * (high - low)


@dataclass
class Collector:
    """Steps the training envs for one epoch and fills the rollout buffer."""

    cfg: TrainConfig
    envs: Any
    agent: Agent
    normalizer: RunningMeanStd
    tracker: EpisodeTracker
    generator: torch.Generator
    obs: np.ndarray
    """Raw (unnormalised) current observations of the envs."""
    normalizer_learns: bool = True
    """Whether :meth:`collect` updates the normaliser with the observations it sees (set per
    epoch by the training loop from :attr:`~safecl.config.TrainConfig.obs_normalizer`)."""

    def bootstrap_rows(self, next_obs: np.ndarray, done: np.ndarray, info: dict) -> np.ndarray:
        """The critics' inputs for the values V(s_{t+1}) of one step, a float32 ``(N, obs)`` array.

        Where an episode ended, s_{t+1} is the true final state ``info["final_obs"]`` (the
        vector env has already reset that env); with ``bootstrap_obs="raw"`` it goes to the
        critics unnormalised, as in the authors' code (only the time-limit cut uses it: a
        terminated step's value is masked), with ``"normalized"`` normalised like the rest.
        """
        rows = self.normalizer.normalize(next_obs, self.cfg.obs_clip)
        raw = self.cfg.bootstrap_obs == "raw"
        for i in np.flatnonzero(done):
            final = np.asarray(info["final_obs"][i])
            rows[i] = final if raw else self.normalizer.normalize(final[None], self.cfg.obs_clip)[0]
        return rows

    def reset(self) -> None:
        """Reset every env (a task switch) and drop the episodes in progress."""
        self.obs, _ = self.envs.reset()
        self.tracker.discard_in_progress()

    @torch.no_grad()
    def collect(self, visit_id: int) -> tuple[RolloutBatch, dict[str, float]]:
        """One epoch of data, ``steps_per_env`` steps of every env.

        The agent's acting policy (:meth:`~safecl.agents.base.Agent.acting_policy`) gives each
        step's actions, log-probabilities and values. The values of step t's true next states
        need the normaliser as it was at step t, so those rows are normalised right after the env
        step and handed to the policy with step t+1's observations (the epoch's last ones on
        their own, after the loop). The per-step bookkeeping that does not feed the next action
        (reward shaping, the termination mask of the bootstrap values, the episode tracker) runs
        once on the whole epoch, element for element as a step-by-step loop would.

        The loop's three parts are methods of their own (:meth:`begin`, :meth:`observe`,
        :meth:`act`, then :meth:`end`), so that a batch of seeds
        (:mod:`safecl.training.seed_batch`) can run them for several collectors in lockstep with
        one policy forward for all of them.
        """
        epoch = self.begin()
        policy = self.agent.acting_policy()
        for t in range(self.cfg.steps_per_env):
            obs_t = self.observe(epoch)
            t0 = time.perf_counter()
            step = policy.step(obs_t, self.generator, bootstrap=epoch.pending)
            epoch.t_inference += time.perf_counter() - t0
            self.act(epoch, t, obs_t, step)
        return self.end(epoch, policy, visit_id)

    def begin(self) -> "EpochArrays":
        """The arrays an epoch of :meth:`collect` fills."""
        cfg = self.cfg
        T, N = cfg.steps_per_env, cfg.num_envs
        space = self.envs.single_action_space
        return EpochArrays(RolloutBuffer(T, N, self.obs.shape[1], space.shape[0]),
                           space.low.astype(np.float64), space.high.astype(np.float64), T, N)

    def observe(self, epoch: "EpochArrays") -> np.ndarray:
        """A step's first part: the normaliser learns the envs' observations (when it learns),
        which are then normalised and clipped: the policy's input."""
        t0 = time.perf_counter()
        if self.normalizer_learns:
            self.normalizer.update(self.obs)
        obs_t = self.normalizer.normalize(self.obs, self.cfg.obs_clip)
        epoch.t_inference += time.perf_counter() - t0
        return obs_t

    def act(self, epoch: "EpochArrays", t: int, obs_t: np.ndarray, step: ActingStep) -> None:
        """A step's second part: store the policy's ``step`` (and the previous step's bootstrap
        values), step the envs on its actions and keep what they return."""
        t0 = time.perf_counter()
        if epoch.pending is not None:
            epoch.next_v_r[t - 1], epoch.next_v_c[t - 1] = step.next_values
        epoch.obs[t], epoch.act[t], epoch.logp[t] = obs_t, step.act, step.logp
        epoch.v_r[t], epoch.v_c[t] = step.value_r, step.value_c
        env_act = scale_action(step.act, epoch.low, epoch.high)
        t1 = time.perf_counter()
        next_obs, reward, term, trunc, info = self.envs.step(env_act)
        t2 = time.perf_counter()
        epoch.done[t] = np.logical_or(term, trunc)
        epoch.terminated[t] = term
        epoch.rewards[t] = reward
        epoch.costs[t] = info["cost"]  # the step's own cost in every env (safecl.envs.vector)
        epoch.pending = self.bootstrap_rows(next_obs, epoch.done[t], info)
        self.obs = next_obs
        epoch.t_inference += (t1 - t0) + (time.perf_counter() - t2)
        epoch.t_env += t2 - t1

    def end(self, epoch: "EpochArrays", policy: Any, visit_id: int) -> tuple[RolloutBatch, dict[str, float]]:
        """After the epoch's last step: the last bootstrap values, the learning rewards, GAE, the
        episode tracker, and the epoch's log values."""
        cfg, buf, T = self.cfg, epoch.buffer, epoch.steps
        t0 = time.perf_counter()
        epoch.next_v_r[T - 1], epoch.next_v_c[T - 1] = policy.values(epoch.pending)
        keep = torch.from_numpy(~epoch.terminated).float()
        buf.next_values_r.copy_(torch.from_numpy(epoch.next_v_r) * keep)
        buf.next_values_c.copy_(torch.from_numpy(epoch.next_v_c) * keep)
        shaped = self.agent.learning_reward(torch.from_numpy(epoch.rewards), torch.from_numpy(epoch.costs))
        buf.rewards.copy_(shaped)
        buf.costs.copy_(torch.from_numpy(epoch.costs))
        buf.episode_end.copy_(torch.from_numpy(epoch.done))
        buf.episode_end[T - 1] = True
        self.tracker.start_epoch()
        shaped_np = shaped.numpy()
        for t in range(T):
            self.tracker.step(epoch.rewards[t], shaped_np[t], epoch.costs[t], epoch.done[t], visit_id)
        epoch.t_inference += time.perf_counter() - t0

        logs = {**self.tracker.window_means(visit_id), **self.tracker.epoch_means(),
                C.TIME_ENV: epoch.t_env, C.TIME_INFERENCE: epoch.t_inference}
        # J_c for the constrained agents (TrainConfig.cost_estimate); an epoch in which no
        # episode ended falls back on the window, and a run that has finished none on 0.
        mean_cost = logs[C.COST_SAFEPO] if cfg.cost_estimate == "epoch-mean" else math.nan
        if math.isnan(mean_cost):
            mean_cost = logs[C.COST]
        batch = buf.finish(cfg.gamma, cfg.gae_lambda, cfg.cost_gae_lambda,
                           0.0 if math.isnan(mean_cost) else mean_cost)
        return batch, logs


class EpochArrays:
    """What one epoch of :meth:`Collector.collect` fills: the rollout buffer (its arrays as numpy
    views), the bootstrap values, rewards, costs and episode flags per step and env, the previous
    step's normalised true next states (``pending``) and the epoch's clocks."""

    def __init__(self, buffer: RolloutBuffer, low: np.ndarray, high: np.ndarray, steps: int,
                 num_envs: int) -> None:
        self.buffer, self.low, self.high, self.steps = buffer, low, high, steps
        self.obs, self.act, self.logp = buffer.obs.numpy(), buffer.act.numpy(), buffer.logp.numpy()
        self.v_r, self.v_c = buffer.values_r.numpy(), buffer.values_c.numpy()
        shape = (steps, num_envs)
        self.next_v_r = np.zeros(shape, np.float32)
        self.next_v_c = np.zeros(shape, np.float32)
        self.rewards, self.costs = np.zeros(shape), np.zeros(shape)
        self.terminated = np.zeros(shape, bool)
        self.done = np.zeros(shape, bool)
        self.pending: np.ndarray | None = None
        """The normalised true next states of the previous step (None before the first)."""
        self.t_inference = 0.0
        self.t_env = 0.0
