"""The one on-policy training loop that every agent shares.

Per epoch (spec §3; paper Sec. III):

1. if a task visit starts, switch every env to the new task together and reset them (the robot is
   repaired between missions, so no episode straddles two tasks);
2. collect ``steps_per_epoch`` steps from the vector env: running observation normalisation,
   actions mapped onto the action bounds (not clipped, see :func:`scale_action`), rewards shaped
   by the agent's hook, values of the true
   next state stored for bootstrapping at truncation and at the epoch cut (see
   :mod:`safecl.agents.buffer`);
3. GAE for reward and cost, then ``agent.update``;
4. if the task visit ends here, tell the agent (EWC computes its Fisher on this epoch's samples);
5. evaluate the deterministic policy on every task in separate eval envs when due;
6. append one row to ``progress.csv`` and checkpoint when due.

The speed settings of the config change how, not what: ``compute_backend`` makes
:func:`~safecl.agents.make_agent` build the agent's fast variant (:mod:`safecl.fast`: its own
acting policy, updates and Fisher), the same maths up to float rounding; ``processes`` steps the
envs in several processes, bit-identically (and runs the fast agents' critic steps in a second
process). Either way a run is deterministic for its config and resumes exactly.

A run folder holds ``config.json`` (the resolved config, package versions and git commit),
``progress.csv`` (one row per epoch, SafePO's column names where they mean the same), ``status.json``,
``checkpoints/last.pt`` and ``policies/`` (small policy snapshots: one at the end of every task
visit, ``visit<k>-<task>.pt``, and ``last.pt``; see :mod:`safecl.policy`). Checkpoints hold everything the next epoch depends on (networks,
optimisers, normaliser, EWC memory, Lagrange state, RNG states, simulator states, schedule
position) and a copy of ``progress.csv``; they are written atomically with a checksum and load
with ``torch.load(weights_only=True)`` (read them with :func:`safecl.runfolder.read_checkpoint`,
which verifies the checksum and unwraps the state); a run killed at any moment and resumed
reproduces the uninterrupted ``progress.csv`` exactly (timing columns aside). One process at a
time writes a run folder (a lock on ``.lock``), and a resume verifies the folder first and
repairs what a crash can leave behind: :mod:`safecl.runfolder`.
"""

from __future__ import annotations

import csv
import io
import math
import os
import platform
import subprocess
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from safecl.agents import UpdateProgress, make_agent
from safecl.agents.base import Agent
from safecl.agents.buffer import RolloutBatch, RolloutBuffer
from safecl.agents.normalization import RunningMeanStd
from safecl.config import TrainConfig, config_hash
from safecl.envs import (
    TaskSchedule,
    get_vec_env_state,
    make_env,
    make_vec_env,
    set_vec_env_state,
    set_vec_task,
)
from safecl.policy import POLICY_DIR, policy_state, save_policy, snapshot_name
from safecl.runfolder import (
    FolderLock,
    RunFolderError,
    atomic_write_bytes,
    atomic_write_text,
    check_out_path,
    config_from_document,
    encode_checkpoint,
    is_finished_run,
    open_run,
    read_json_object,
    read_status,
    write_status,
)

TIMING_PREFIX = "Time/"
"""Columns that measure wall time; everything else in progress.csv is deterministic."""


class NonFiniteLossError(FloatingPointError):
    """A loss became NaN or infinite; the run stops and its last good checkpoint is kept."""


# --- episode bookkeeping ------------------------------------------------------------------------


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
        if not self.recent:
            nan = float("nan")
            return {"Metrics/EpRet": nan, "Metrics/EpCost": nan, "Metrics/EpLen": nan,
                    "Metrics/EpRetShaped": nan, "Metrics/WindowPure": 0.0}
        arr = np.array([e[:4] for e in self.recent], dtype=np.float64)
        pure = len(self.recent) == self.window and all(e[4] == visit_id for e in self.recent)
        return {
            "Metrics/EpRet": arr[:, 0].mean(),
            "Metrics/EpCost": arr[:, 2].mean(),
            "Metrics/EpLen": arr[:, 3].mean(),
            "Metrics/EpRetShaped": arr[:, 1].mean(),
            "Metrics/WindowPure": float(pure),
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
            "Episodes/Finished": float(len(eps)),
            "Episodes/EpRet": float(np.mean([e[0] for e in eps])) if eps else nan,
            "Episodes/EpCost": float(np.mean([e[2] for e in eps])) if eps else nan,
            "Metrics/EpRetSafePO": float(ends[:, 0].mean()) if len(ends) else nan,
            "Metrics/EpCostSafePO": float(ends[:, 1].mean()) if len(ends) else nan,
        }

    def state_dict(self) -> dict:
        return {"ret": self.ret.tolist(), "shaped": self.shaped.tolist(), "cost": self.cost.tolist(),
                "length": self.length.tolist(), "recent": [list(e) for e in self.recent]}

    def load_state_dict(self, state: dict) -> None:
        self.ret = np.array(state["ret"], dtype=np.float64)
        self.shaped = np.array(state["shaped"], dtype=np.float64)
        self.cost = np.array(state["cost"], dtype=np.float64)
        self.length = np.array(state["length"], dtype=np.int64)
        self.recent = deque((tuple(e) for e in state["recent"]), maxlen=self.window)


# --- collection and evaluation ------------------------------------------------------------------


def _step_field(info: dict, key: str, done: np.ndarray, num_envs: int) -> np.ndarray:
    """A per-step info value for every env, taken from ``final_info`` where an episode ended.

    With SAME_STEP autoreset the info of a finished env is its reset info; the step's own values
    (the cost of the final step among them) are in ``info["final_info"]``.
    """
    values = np.asarray(info.get(key, np.zeros(num_envs)), dtype=np.float64).copy()
    if done.any() and "final_info" in info:
        final = np.asarray(info["final_info"][key], dtype=np.float64)
        values[done] = final[done]
    return values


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
        """
        cfg = self.cfg
        T, N = cfg.steps_per_env, cfg.num_envs
        space = self.envs.single_action_space
        low, high = space.low.astype(np.float64), space.high.astype(np.float64)
        buf = RolloutBuffer(T, N, self.obs.shape[1], space.shape[0])
        obs_b, act_b, logp_b = buf.obs.numpy(), buf.act.numpy(), buf.logp.numpy()
        v_r_b, v_c_b = buf.values_r.numpy(), buf.values_c.numpy()
        next_v_r, next_v_c = np.zeros((T, N), np.float32), np.zeros((T, N), np.float32)
        rewards, costs = np.zeros((T, N)), np.zeros((T, N))
        terminated, done = np.zeros((T, N), bool), np.zeros((T, N), bool)
        policy = self.agent.acting_policy()
        pending: np.ndarray | None = None  # normalised true next states of the previous step
        t_inference = t_env = 0.0
        for t in range(T):
            t0 = time.perf_counter()
            self.normalizer.update(self.obs)
            obs_t = self.normalizer.normalize(self.obs, cfg.obs_clip)
            step = policy.step(obs_t, self.generator, bootstrap=pending)
            if pending is not None:
                next_v_r[t - 1], next_v_c[t - 1] = step.next_values
            obs_b[t], act_b[t], logp_b[t] = obs_t, step.act, step.logp
            v_r_b[t], v_c_b[t] = step.value_r, step.value_c
            env_act = scale_action(step.act, low, high)
            t1 = time.perf_counter()
            next_obs, reward, term, trunc, info = self.envs.step(env_act)
            t2 = time.perf_counter()
            done[t] = np.logical_or(term, trunc)
            terminated[t] = term
            rewards[t] = reward
            costs[t] = _step_field(info, "cost", done[t], N)
            pending = self.bootstrap_rows(next_obs, done[t], info)
            self.obs = next_obs
            t_inference += (t1 - t0) + (time.perf_counter() - t2)
            t_env += t2 - t1
        t0 = time.perf_counter()
        next_v_r[T - 1], next_v_c[T - 1] = policy.values(pending)
        keep = torch.from_numpy(~terminated).float()
        buf.next_values_r.copy_(torch.from_numpy(next_v_r) * keep)
        buf.next_values_c.copy_(torch.from_numpy(next_v_c) * keep)
        shaped = self.agent.learning_reward(torch.from_numpy(rewards), torch.from_numpy(costs))
        buf.rewards.copy_(shaped)
        buf.costs.copy_(torch.from_numpy(costs))
        buf.episode_end.copy_(torch.from_numpy(done))
        buf.episode_end[T - 1] = True
        self.tracker.start_epoch()
        shaped_np = shaped.numpy()
        for t in range(T):
            self.tracker.step(rewards[t], shaped_np[t], costs[t], done[t], visit_id)
        t_inference += time.perf_counter() - t0

        logs = {**self.tracker.window_means(visit_id), **self.tracker.epoch_means(),
                "Time/Env": t_env, "Time/Inference": t_inference}
        # J_c for the constrained agents (TrainConfig.cost_estimate); an epoch in which no
        # episode ended falls back on the window, and a run that has finished none on 0.
        mean_cost = logs["Metrics/EpCostSafePO"] if cfg.cost_estimate == "epoch-mean" else math.nan
        if math.isnan(mean_cost):
            mean_cost = logs["Metrics/EpCost"]
        batch = buf.finish(cfg.gamma, cfg.gae_lambda, cfg.cost_gae_lambda,
                           0.0 if math.isnan(mean_cost) else mean_cost)
        return batch, logs


def evaluation_seed(seed: int, epoch: int, task_index: int, episode: int) -> int:
    """Seed of one evaluation episode: independent of training randomness, so resumable."""
    return int(np.random.SeedSequence([seed, epoch, task_index, episode, 7]).generate_state(1)[0])


def evaluate(cfg: TrainConfig, eval_env: Any, agent: Agent, normalizer: RunningMeanStd,
             epoch: int) -> dict[str, float]:
    """Deterministic-policy return, cost and length on every task, in a separate eval env.

    The action is the mean of the agent's acting policy.
    """
    space = eval_env.action_space
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    policy = agent.acting_policy()
    logs: dict[str, float] = {}
    for task_index, task in enumerate(dict.fromkeys(cfg.tasks)):
        eval_env.unwrapped.set_task(task)
        rets, costs, lens = [], [], []
        for ep in range(cfg.eval_episodes):
            obs, _ = eval_env.reset(seed=evaluation_seed(cfg.seed, epoch, task_index, ep))
            total_r = total_c = 0.0
            length = 0
            done = False
            while not done:
                act = policy.mean_action(normalizer.normalize(obs[None], cfg.obs_clip))
                env_act = scale_action(act[0], low, high)
                obs, reward, terminated, truncated, info = eval_env.step(env_act)
                total_r += float(reward)
                total_c += float(info["cost"])
                length += 1
                done = terminated or truncated
            rets.append(total_r)
            costs.append(total_c)
            lens.append(length)
        logs[f"Eval/{task}/EpRet"] = float(np.mean(rets))
        logs[f"Eval/{task}/EpCost"] = float(np.mean(costs))
        logs[f"Eval/{task}/EpLen"] = float(np.mean(lens))
    return logs


def eval_columns(cfg: TrainConfig) -> dict[str, float]:
    return {f"Eval/{task}/{m}": float("nan")
            for task in dict.fromkeys(cfg.tasks) for m in ("EpRet", "EpCost", "EpLen")}


# --- run folder ---------------------------------------------------------------------------------


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _versions() -> dict[str, str]:
    import gymnasium
    import mujoco

    import safecl

    return {"python": platform.python_version(), "torch": torch.__version__,
            "numpy": np.__version__, "gymnasium": gymnasium.__version__,
            "mujoco": mujoco.__version__, "safecl": safecl.__version__}


def run_config_document(cfg: TrainConfig) -> dict[str, Any]:
    """The content of ``config.json``: the config plus what it implies and where it ran."""
    return {
        **cfg.to_dict(),
        "schedule": {"tasks": list(cfg.tasks), "steps_per_task": cfg.steps_per_task},
        "epochs_per_task": cfg.epochs_per_task,
        "total_epochs": cfg.total_epochs,
        "config_hash": config_hash(cfg),
        "versions": _versions(),
        "git_commit": _git_commit(),
    }


def load_run_config(run_dir: str | Path) -> TrainConfig:
    """The :class:`TrainConfig` stored in a run folder's ``config.json``."""
    path = Path(run_dir) / "config.json"
    return config_from_document(read_json_object(path), path)


def run_status(run_dir: str | Path) -> dict[str, Any]:
    """``{"state": "finished"|"running"|"failed"|"missing", "epoch": k, ...}`` of a run folder.

    A ``status.json`` that cannot be read raises :class:`~safecl.runfolder.CorruptFileError`.
    """
    return read_status(run_dir)


def _to_safe(obj: Any) -> Any:
    """numpy arrays and scalars -> tensors and Python numbers, so ``weights_only`` loads it."""
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(obj).copy())}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: _to_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_safe(v) for v in obj]
    return obj


def _from_safe(obj: Any) -> Any:
    if isinstance(obj, dict):
        if set(obj) == {"__ndarray__"}:
            return obj["__ndarray__"].numpy()
        return {k: _from_safe(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_from_safe(v) for v in obj]
    return obj


class ProgressLog:
    """``progress.csv``: one row per epoch, fixed columns, each row fsynced as it is written.

    The log keeps its own text (header and rows, as written) so that every checkpoint can carry a
    copy of it: a resume restores rows the file lost (:func:`safecl.runfolder.open_run`).
    """

    def __init__(self, path: Path, lines: list[str] | None = None) -> None:
        self.path = path
        self.lines: list[str] = list(lines or [])
        self.columns: list[str] | None = next(csv.reader([self.lines[0]])) if self.lines else None

    def rewrite(self) -> None:
        """Make the file hold exactly the kept lines (the rows up to the resumed checkpoint)."""
        atomic_write_text(self.path, "".join(self.lines))

    def text(self) -> str:
        return "".join(self.lines)

    def append(self, row: dict[str, Any]) -> None:
        new_file = self.columns is None
        if new_file:
            self.columns = list(row)
        missing = set(row) ^ set(self.columns)
        if missing:
            raise RuntimeError(f"progress row columns changed: {sorted(missing)}")
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.columns)
        if new_file:
            writer.writeheader()
        writer.writerow({k: repr(float(v)) if isinstance(v, (float, np.floating)) else v
                         for k, v in row.items()})
        text = buf.getvalue()
        with open(self.path, "w" if new_file else "a", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        self.lines.extend(text.splitlines(keepends=True))


# --- the loop -----------------------------------------------------------------------------------


class _NonFiniteGuard:
    """Turns a numerical blow-up inside an epoch into one :class:`NonFiniteLossError`.

    The agents raise ``FloatingPointError`` for a non-finite loss; in the plain agents a NaN or an
    infinity in the actor reaches ``torch.distributions.Normal`` first, whose ``ValueError``
    carries a whole tensor dump. Either way the error names the epoch and the checkpoint kept,
    in one line.
    """

    def __init__(self, agent: Agent, ckpt_path: Path, epoch: int) -> None:
        self.agent, self.ckpt_path, self.epoch = agent, ckpt_path, epoch

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, exc, tb) -> bool:  # noqa: ANN001
        if exc is None or isinstance(exc, NonFiniteLossError):
            return False
        non_finite = isinstance(exc, FloatingPointError) or (
            isinstance(exc, ValueError) and ("invalid values" in str(exc) or not all(
                torch.isfinite(p).all() for p in self.agent.model.parameters())))
        if not non_finite:
            return False
        first = str(exc).splitlines()[0].rstrip(":")
        if len(first) > 160:
            first = first[:157] + "..."
        kept = (f"its last good checkpoint is kept in {self.ckpt_path}" if self.ckpt_path.exists()
                else "no checkpoint had been written yet")
        raise NonFiniteLossError(
            f"non-finite values in epoch {self.epoch} ({first}); the run stopped and {kept}; "
            "lower the learning rates or check the config") from exc


@dataclass
class RunResult:
    run_dir: Path
    epochs: int
    finished: bool


def train(
    cfg: TrainConfig,
    out: str | Path,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress_bar: bool = True,
    stop_after_epochs: int | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_epoch: Callable[[dict[str, Any]], None] | None = None,
) -> RunResult:
    """Train ``cfg`` into the run folder ``out``; see the module docstring for the folder.

    ``resume`` continues from the last checkpoint (a finished run is returned as is) after
    verifying it (:func:`safecl.runfolder.open_run`: checksum, config hash, log and status);
    ``overwrite`` replaces the run the folder holds, and nothing that is not a run. The call
    holds the folder's writer lock throughout (:class:`~safecl.runfolder.RunBusyError` if another
    process has it). ``stop_after_epochs`` ends the call early, and ``should_stop()`` (polled
    before the first epoch and after every epoch, e.g. set by a SIGTERM handler) ends it when it
    returns True; both checkpoint first, so a later ``resume`` carries on exactly. ``on_epoch``
    receives each row.
    """
    out = check_out_path(out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        lock = FolderLock(out).acquire()
    except PermissionError:  # e.g. a finished run in a read-only copy of the results
        if resume and is_finished_run(out) and config_hash(load_run_config(out)) == config_hash(cfg):
            return RunResult(out, cfg.total_epochs, True)
        raise
    try:
        return _train_locked(cfg, out, resume=resume, overwrite=overwrite, progress_bar=progress_bar,
                             stop_after_epochs=stop_after_epochs, should_stop=should_stop,
                             on_epoch=on_epoch)
    finally:
        lock.release()


def _train_locked(
    cfg: TrainConfig,
    out: Path,
    *,
    resume: bool,
    overwrite: bool,
    progress_bar: bool,
    stop_after_epochs: int | None,
    should_stop: Callable[[], bool] | None,
    on_epoch: Callable[[dict[str, Any]], None] | None,
) -> RunResult:
    """:func:`train` once the folder's lock is held."""
    opened = open_run(cfg, out, resume, overwrite, run_config_document)
    if opened.finished:
        return RunResult(out, cfg.total_epochs, True)
    if should_stop is not None and should_stop():  # e.g. Ctrl-C during start-up: nothing to save
        return RunResult(out, opened.start_epoch, False)

    torch.set_num_threads(cfg.torch_threads)
    schedule = TaskSchedule(tuple(cfg.tasks), cfg.steps_per_task)
    envs = make_vec_env(cfg.robot, cfg.num_envs, cfg.seed, task=cfg.tasks[0],
                        fault_model=cfg.fault_model, **cfg.env_kwargs(),
                        processes=cfg.processes)
    eval_env = make_env(cfg.robot, task=cfg.tasks[0], fault_model=cfg.fault_model,
                        **cfg.env_kwargs())
    obs_dim = envs.single_observation_space.shape[0]
    act_dim = envs.single_action_space.shape[0]
    agent = make_agent(cfg, obs_dim, act_dim)
    normalizer = RunningMeanStd((obs_dim,))
    tracker = EpisodeTracker(cfg.num_envs, cfg.episode_window)
    action_generator = torch.Generator().manual_seed(cfg.seed)
    obs, _ = envs.reset(seed=cfg.seed)
    collector = Collector(cfg, envs, agent, normalizer, tracker, action_generator, obs)
    log = ProgressLog(out / "progress.csv", opened.log_lines)
    ckpt_path = out / "checkpoints" / "last.pt"

    start_epoch = 0
    if opened.state is not None:
        state = opened.state
        start_epoch = int(state["epoch"])
        agent.load_state_dict(state["agent"])
        normalizer.load_state_dict(_from_safe(state["normalizer"]))
        tracker.load_state_dict(state["tracker"])
        action_generator.set_state(state["action_generator"])
        set_vec_task(envs, state["task"])
        set_vec_env_state(envs, _from_safe(state["env_states"]))
        collector.obs = _from_safe(state["obs"])
    log.rewrite()
    tb_log = None
    if cfg.tensorboard:
        from safecl.tblog import TensorBoardLog

        tb_log = TensorBoardLog(out, log.path)  # rebuilt from the (truncated) progress.csv

    def save_checkpoint(epochs_done: int, task: str) -> None:
        state = {
            "epoch": epochs_done,
            "task": task,
            "agent": agent.state_dict(),
            "normalizer": _to_safe(normalizer.state_dict()),
            "tracker": tracker.state_dict(),
            "action_generator": action_generator.get_state(),
            "env_states": _to_safe(get_vec_env_state(envs)),
            "obs": _to_safe(collector.obs),
            "config_hash": config_hash(cfg),
            "progress_csv": log.text(),
        }
        atomic_write_bytes(ckpt_path, encode_checkpoint(state))
        save_policy_snapshot("last", epochs_done, task)
        write_status(out, "finished" if epochs_done == cfg.total_epochs else "running",
                     epochs_done, cfg.total_epochs)

    def save_policy_snapshot(name: str, epochs_done: int, task: str) -> None:
        # The actor and normaliser alone, small enough to commit (see safecl.policy).
        space = envs.single_action_space
        save_policy(policy_state(agent.model, normalizer, cfg, space.low, space.high, task=task,
                                 epoch=epochs_done,
                                 total_steps=epochs_done * cfg.steps_per_epoch,
                                 config_hash=config_hash(cfg)),
                    out / POLICY_DIR / f"{name}.pt")

    segments = schedule.segments()
    visit_ids = {(seg[2], seg[3]): i for i, seg in enumerate(segments)}
    bar = None
    if progress_bar:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg.total_epochs, initial=start_epoch, unit="epoch",
                   desc=f"{cfg.robot}/{cfg.algo}/s{cfg.seed}", dynamic_ncols=True)
    epochs_run = 0
    try:
        for epoch in range(start_epoch, cfg.total_epochs):
            t_start = time.perf_counter()
            step = epoch * cfg.steps_per_epoch
            task, visit = schedule.visit_at(step)
            index = schedule.index_at(step)
            first_of_visit = epoch % cfg.epochs_per_task == 0
            last_of_visit = (epoch + 1) % cfg.epochs_per_task == 0
            if first_of_visit and epoch > 0:
                set_vec_task(envs, task)
                collector.reset()

            with _NonFiniteGuard(agent, ckpt_path, epoch + 1):
                batch, row_stats = collector.collect(visit_ids[(task, visit)])
                t_rollout = time.perf_counter() - t_start
                update_logs = agent.update(batch, UpdateProgress(epoch, cfg.total_epochs))
                t_update = time.perf_counter() - t_start - t_rollout
                t_fisher = 0.0
                if last_of_visit:
                    t0 = time.perf_counter()
                    agent.on_task_end(task, batch)
                    t_fisher = time.perf_counter() - t0
                evals = eval_columns(cfg)
                t_eval = 0.0
                due = (epoch + 1) % cfg.eval_every == 0 if cfg.eval_every else last_of_visit
                if due:
                    t0 = time.perf_counter()
                    evals.update(evaluate(cfg, eval_env, agent, normalizer, epoch))
                    t_eval = time.perf_counter() - t0
            t_total = time.perf_counter() - t_start
            row: dict[str, Any] = {
                "Train/Epoch": epoch + 1,
                "Train/TotalSteps": (epoch + 1) * cfg.steps_per_epoch,
                "Task/Name": task,
                "Task/Index": index,
                "Task/Visit": visit,
                **{k: v for k, v in row_stats.items() if not k.startswith(TIMING_PREFIX)},
                **update_logs,
                **evals,
                "Time/Rollout": t_rollout,
                "Time/Env": row_stats["Time/Env"],
                "Time/Inference": row_stats["Time/Inference"],
                "Time/Update": t_update,
                "Time/Fisher": t_fisher,
                "Time/Eval": t_eval,
                "Time/Total": t_total,
                "Time/StepsPerSecond": cfg.steps_per_epoch / t_rollout if t_rollout > 0 else float("nan"),
            }
            log.append(row)
            if tb_log is not None:
                tb_log.append(row)
            epochs_run += 1
            done = epoch + 1 == cfg.total_epochs
            stopping = (stop_after_epochs is not None and epochs_run >= stop_after_epochs) or (
                should_stop is not None and should_stop())
            if last_of_visit:
                save_policy_snapshot(snapshot_name(index, task), epoch + 1, task)
            if done or last_of_visit or stopping or (epoch + 1) % cfg.checkpoint_every == 0:
                save_checkpoint(epoch + 1, task)
            if on_epoch is not None:
                on_epoch(row)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(task=task, ret=f"{row['Metrics/EpRet']:.0f}",
                                cost=f"{row['Metrics/EpCost']:.1f}",
                                sps=f"{cfg.steps_per_epoch / t_total:.0f}")
            if stopping and not done:
                return RunResult(out, epoch + 1, False)
    except NonFiniteLossError:
        status = run_status(out)
        write_status(out, "failed", status.get("epoch", 0), cfg.total_epochs)
        raise
    finally:
        if bar is not None:
            bar.close()
        envs.close()
        eval_env.close()
        agent.close()
        if tb_log is not None:
            tb_log.close()
    return RunResult(out, cfg.total_epochs, True)
