"""The one on-policy training loop that every agent shares.

Per epoch (spec §3; paper Sec. III):

1. if a task visit starts, switch every env to the new task together and reset them (the robot is
   repaired between missions, so no episode straddles two tasks);
2. collect ``steps_per_epoch`` steps from the vector env through the agent's acting policy
   (:mod:`safecl.training.rollout`: observation normalisation, unclipped action scaling, reward shaping,
   time-limit bootstrapping);
3. GAE for reward and cost, then ``agent.update``;
4. if the task visit ends here, tell the agent (EWC computes its Fisher on this epoch's samples;
   with ``ewc_learned_return`` only if the visit's training return reached it);
5. evaluate the deterministic policy on every task in a separate eval env when due
   (:mod:`safecl.training.train_eval`);
6. append one row to ``progress.csv`` (column names: :mod:`safecl.columns`) and checkpoint when
   due.

Steps 1-5 are :meth:`_Run.epoch`, which returns the row; :func:`_train_locked` builds the run
once and, per epoch, records the row and writes the snapshots and checkpoints that are due. How a
call trains (resume or not, when to stop, what to tell) is one :class:`TrainOptions`.

The speed settings of the config change how, not what: ``compute_backend`` makes
:func:`~safecl.agents.make_agent` build the agent's fast variant (:mod:`safecl.fast`: its own
acting policy, updates and Fisher), the same maths up to float rounding; ``processes`` steps the
envs in several processes, bit-identically (and runs the fast agents' critic steps in a second
process). Either way a run is deterministic for its config and resumes exactly.

A run folder holds ``config.json`` (the resolved config, package versions and git commit),
``progress.csv`` (one row per epoch, SafePO's column names where they mean the same), ``status.json``,
``checkpoints/last.pt`` (and ``checkpoints/epoch<k>.pt``, kept where the config's
``keep_checkpoint`` asks) and ``policies/`` (small policy snapshots: one at the end of every task
visit, ``visit<k>-<task>.pt``, and ``last.pt``; see :mod:`safecl.acting.policy`). A checkpoint holds
everything the next epoch depends on, gathered by
:class:`~safecl.training.state.TrainingState` (networks, optimisers,
normaliser, EWC memory, Lagrange state, RNG states, simulator states, schedule position), and a
copy of ``progress.csv``; it is written atomically with a checksum and loads with
``torch.load(weights_only=True)`` (read one with :func:`safecl.runfolder.read_checkpoint`, which
verifies the checksum and unwraps the state). A run killed at any moment and resumed reproduces
the uninterrupted ``progress.csv`` exactly (timing columns aside). One process at a time writes a
run folder (a lock on ``.lock``), and a resume verifies the folder first and repairs what a crash
can leave behind: :mod:`safecl.runfolder`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import torch

from safecl import columns as C
from safecl.acting.policy import policy_state, save_policy, snapshot_name
from safecl.agents import UpdateProgress, make_agent
from safecl.agents.base import Agent
from safecl.agents.normalization import RunningMeanStd
from safecl.config import TrainConfig
from safecl.envs import TaskSchedule, make_env, make_vec_env, set_vec_task
from safecl.identity import config_hash
from safecl.runfolder import (
    FolderLock,
    ProgressLog,
    RunFolder,
    atomic_write_bytes,
    check_out_path,
    encode_checkpoint,
    is_finished_run,
    kept_checkpoint_path,
    load_run_config,
    new_sitting,
    open_run,
    run_config_document,
    run_sittings,
    run_status,
    sittings_before,
    write_status,
)
from safecl.training.rollout import Collector, EpisodeTracker
from safecl.training.state import TrainingState
from safecl.training.train_eval import eval_columns, evaluate

__all__ = ["NonFiniteLossError", "RunResult", "TrainOptions", "make_envs", "train"]


class NonFiniteLossError(FloatingPointError):
    """A loss became NaN or infinite; the run stops and its last good checkpoint is kept."""


@dataclass(frozen=True)
class TrainOptions:
    """How one :func:`train` call trains a run folder (the config says what is trained).

    ``resume`` continues from the last checkpoint (a finished run is returned as is);
    ``overwrite`` replaces the run the folder holds. ``stop_after_epochs`` ends the call after
    that many epochs, and ``should_stop()`` (polled before the first epoch and after every epoch,
    e.g. set by a SIGTERM handler) ends it when it returns True; both checkpoint first, so a later
    ``resume`` carries on exactly. ``on_epoch`` receives each row; ``progress_bar`` shows a tqdm
    bar.
    """

    resume: bool = False
    overwrite: bool = False
    progress_bar: bool = True
    stop_after_epochs: int | None = None
    should_stop: Callable[[], bool] | None = None
    on_epoch: Callable[[dict[str, Any]], None] | None = None


@dataclass
class RunResult:
    """What :func:`train` did: the run folder, the epochs done, and whether the run is finished.
    ``failure``: why a run of a seed batch stopped on non-finite values (:mod:`safecl.training.
    seed_batch`; a single run raises :class:`NonFiniteLossError` instead), else empty."""

    run_dir: Path
    epochs: int
    finished: bool
    failure: str = ""


# --- building the run ---------------------------------------------------------------------------


def make_envs(cfg: TrainConfig) -> tuple[Any, Any]:
    """The training vector env (``num_envs`` copies, seeded ``seed + i``) and the eval env, both in
    the sequence's first task."""
    envs = make_vec_env(cfg.robot, cfg.num_envs, cfg.seed, task=cfg.tasks[0],
                        fault_model=cfg.fault_model, **cfg.env_kwargs(),
                        processes=cfg.processes)
    eval_env = make_env(cfg.robot, task=cfg.tasks[0], fault_model=cfg.fault_model,
                        **cfg.env_kwargs())
    return envs, eval_env


class _NonFiniteGuard:
    """Turns a numerical blow-up inside an epoch into one :class:`NonFiniteLossError`.

    The agents raise ``FloatingPointError`` for a non-finite loss, and the actor raises its
    subclass :class:`~safecl.agents.networks.NonFiniteActorError` for a NaN or infinite mean or
    standard deviation (before ``torch.distributions.Normal`` would refuse it with a whole tensor
    dump); another error counts as a blow-up only when the agent's parameters are no longer
    finite. The error names the epoch and the checkpoint kept, in one line.
    """

    def __init__(self, agent: Agent, ckpt_path: Path, epoch: int) -> None:
        self.agent, self.ckpt_path, self.epoch = agent, ckpt_path, epoch

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, exc, tb) -> bool:  # noqa: ANN001
        if exc is None or isinstance(exc, NonFiniteLossError):
            return False
        non_finite = isinstance(exc, FloatingPointError) or (isinstance(exc, ValueError) and not all(
            torch.isfinite(p).all() for p in self.agent.model.parameters()))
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


# --- the loop -----------------------------------------------------------------------------------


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
    """Train ``cfg`` into the run folder ``out``; see the module docstring for the folder, and
    :class:`TrainOptions` for the keywords (they are its fields).

    A resume verifies the folder first (:func:`safecl.runfolder.open_run`: checksum, config hash,
    log and status); ``overwrite`` replaces the run the folder holds, and nothing that is not a
    run. The call holds the folder's writer lock throughout
    (:class:`~safecl.runfolder.RunBusyError` if another process has it).
    """
    options = TrainOptions(resume=resume, overwrite=overwrite, progress_bar=progress_bar,
                           stop_after_epochs=stop_after_epochs, should_stop=should_stop,
                           on_epoch=on_epoch)
    out = check_out_path(out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        lock = FolderLock(out).acquire()
    except PermissionError:  # e.g. a finished run in a read-only copy of the results
        if resume and is_finished_run(out) and config_hash(load_run_config(out)) == config_hash(cfg):
            return RunResult(out, cfg.total_epochs, True)
        raise
    try:
        return _train_locked(cfg, out, options)
    finally:
        lock.release()


def visit_learned(cfg: TrainConfig, window_return: float) -> bool:
    """Whether a visit ending with training return ``window_return`` is consolidated: always
    without a gate (``cfg.ewc_learned_return`` None), else when the return reaches the gate (an
    epoch without a finished episode, NaN, does not)."""
    return cfg.ewc_learned_return is None or window_return >= cfg.ewc_learned_return


@dataclass
class _EpochStart:
    """Where an epoch starts (:meth:`_Run.start_epoch`): its task visit and its clock."""

    epoch: int
    task: str
    visit: int
    index: int
    visit_id: int
    """The visit's index in the schedule, which the episode tracker files episodes under."""
    t_start: float

    def collected(self, batch: Any, row_stats: dict[str, float],
                  t_rollout: float | None = None) -> "_Collected":
        """The epoch with its experience collected; ``t_rollout`` the seconds charged to it
        (default: the wall time since the epoch started; a seed batch charges each run its share)."""
        if t_rollout is None:
            t_rollout = time.perf_counter() - self.t_start
        return _Collected(self.epoch, self.task, self.visit, self.index, batch, row_stats, t_rollout)


@dataclass
class _Collected:
    """An epoch's experience, collected and not yet learned from (:meth:`_Run.collect`)."""

    epoch: int
    """0-based."""
    task: str
    visit: int
    index: int
    """The task's index in the sequence (``Task/Index``)."""
    batch: Any
    row_stats: dict[str, float]
    """The collector's log values (episode windows and the rollout's clocks)."""
    t_rollout: float
    """Seconds of steps 1-2."""


class _Run:
    """One run being trained, built once: its envs, agent and collector, its log, and what it
    writes (policy snapshots, checkpoints). :meth:`epoch` trains one epoch and returns its log
    row (:meth:`collect`, the agent's update, :meth:`finish`: a batch of seeds,
    :mod:`safecl.training.seed_batch`, runs the update of several runs between the two);
    :meth:`save` records it and writes what is due. ``seed_batch``: the seeds of the batch
    this run trains in, recorded in its sitting."""

    def __init__(self, cfg: TrainConfig, out: Path, opened: Any,
                 seed_batch: tuple[int, ...] | None = None) -> None:
        self.cfg, self.out, self.folder = cfg, out, RunFolder(out)
        self.key = config_hash(cfg)  # the run's identity, stamped on what it writes
        torch.set_num_threads(cfg.torch_threads)
        self.schedule = TaskSchedule(tuple(cfg.tasks), cfg.steps_per_task)
        self.envs, self.eval_env = make_envs(cfg)
        obs_dim = self.envs.single_observation_space.shape[0]
        act_dim = self.envs.single_action_space.shape[0]
        self.agent = make_agent(cfg, obs_dim, act_dim)
        self.normalizer = RunningMeanStd((obs_dim,))
        tracker = EpisodeTracker(cfg.num_envs, cfg.episode_window)
        action_generator = torch.Generator().manual_seed(cfg.seed)
        obs, _ = self.envs.reset(seed=cfg.seed)
        self.collector = Collector(cfg, self.envs, self.agent, self.normalizer, tracker,
                                   action_generator, obs)
        self.state = TrainingState(self.collector, epoch=0, task=cfg.tasks[0])
        if opened.state is not None:
            self.state.restore(opened.state)
        # the machines the kept epochs trained on, and this one (written with each checkpoint)
        self.sittings = [*sittings_before(run_sittings(out), self.state.epoch),
                         new_sitting(self.state.epoch, seed_batch)]
        self.log = ProgressLog(self.folder.progress_path, opened.log_lines)
        self.log.rewrite()
        self.ckpt_path = self.folder.checkpoint_path
        self.tb_log = None
        if cfg.tensorboard:
            from safecl.training.tblog import TensorBoardLog

            self.tb_log = TensorBoardLog(out, self.log.path)  # rebuilt from the (truncated) progress.csv
        self.visit_ids = {(seg[2], seg[3]): i for i, seg in enumerate(self.schedule.segments())}

    def epoch(self, epoch: int) -> dict[str, Any]:
        """Train epoch ``epoch`` (0-based) and return its log row (not yet written)."""
        collected = self.collect(epoch)
        with _NonFiniteGuard(self.agent, self.ckpt_path, epoch + 1):
            t0 = time.perf_counter()
            update_logs = self.agent.update(collected.batch, UpdateProgress(epoch, self.cfg.total_epochs))
            t_update = time.perf_counter() - t0
        return self.finish(collected, update_logs, t_update)

    def collect(self, epoch: int) -> "_Collected":
        """Steps 1-2 of epoch ``epoch`` (0-based): the schedule, then the epoch's experience."""
        start = self.start_epoch(epoch)
        with _NonFiniteGuard(self.agent, self.ckpt_path, epoch + 1):
            batch, row_stats = self.collector.collect(start.visit_id)
        return start.collected(batch, row_stats)

    def start_epoch(self, epoch: int) -> "_EpochStart":
        """Step 1: the schedule. A new task visit switches and resets every env, and the
        normaliser learns in every epoch, or in the first visit's only (``cfg.obs_normalizer``):
        a function of the epoch, so a resumed run sets it as the uninterrupted one did."""
        cfg = self.cfg
        t_start = time.perf_counter()
        step = epoch * cfg.steps_per_epoch
        task, visit = self.schedule.visit_at(step)
        if epoch % cfg.epochs_per_task == 0 and epoch > 0:
            set_vec_task(self.envs, task)
            self.collector.reset()
        self.collector.normalizer_learns = (cfg.obs_normalizer == "running"
                                            or epoch < cfg.epochs_per_task)
        return _EpochStart(epoch, task, visit, self.schedule.index_at(step),
                           self.visit_ids[(task, visit)], t_start)

    def finish(self, collected: "_Collected", update_logs: dict[str, float],
               t_update: float) -> dict[str, Any]:
        """Steps 4-6 of the epoch ``collected`` holds, after its update (3., which took
        ``t_update`` seconds and logged ``update_logs``): the log row."""
        cfg, agent, epoch, task = self.cfg, self.agent, collected.epoch, collected.task
        last_of_visit = (epoch + 1) % cfg.epochs_per_task == 0
        with _NonFiniteGuard(agent, self.ckpt_path, epoch + 1):
            # 4. a visit's end: EWC's Fisher and anchors.
            t_fisher = 0.0
            if last_of_visit and visit_learned(cfg, collected.row_stats[C.RETURN]):
                t0 = time.perf_counter()
                agent.on_task_end(task, collected.batch)
                t_fisher = time.perf_counter() - t0
            # 5. evaluation on every task, when due.
            evals = eval_columns(cfg)
            t_eval = 0.0
            due = (epoch + 1) % cfg.eval_every == 0 if cfg.eval_every else last_of_visit
            if due:
                t0 = time.perf_counter()
                evals.update(evaluate(cfg, self.eval_env, agent, self.normalizer, epoch))
                t_eval = time.perf_counter() - t0
        t_rollout, row_stats = collected.t_rollout, collected.row_stats
        t_total = t_rollout + t_update + t_fisher + t_eval

        # 6. the log row.
        return {
            C.EPOCH: epoch + 1,
            C.TOTAL_STEPS: (epoch + 1) * cfg.steps_per_epoch,
            C.TASK_NAME: task,
            C.TASK_INDEX: collected.index,
            C.TASK_VISIT: collected.visit,
            **{k: v for k, v in row_stats.items() if not C.is_timing(k)},
            **update_logs,
            **evals,
            C.TIME_ROLLOUT: t_rollout,
            C.TIME_ENV: row_stats[C.TIME_ENV],
            C.TIME_INFERENCE: row_stats[C.TIME_INFERENCE],
            C.TIME_UPDATE: t_update,
            C.TIME_FISHER: t_fisher,
            C.TIME_EVAL: t_eval,
            C.TIME_TOTAL: t_total,
            C.TIME_STEPS_PER_SECOND: (cfg.steps_per_epoch / t_rollout if t_rollout > 0
                                      else float("nan")),
        }

    def record(self, row: dict[str, Any]) -> None:
        """Append ``row`` to the log (and TensorBoard) and move the state past its epoch."""
        self.log.append(row)
        if self.tb_log is not None:
            self.tb_log.append(row)
        self.state.epoch, self.state.task = row[C.EPOCH], row[C.TASK_NAME]

    def snapshot(self, name: str) -> None:
        """The actor and normaliser alone, small enough to commit (see :mod:`safecl.acting.policy`)."""
        cfg, state, space = self.cfg, self.state, self.envs.single_action_space
        save_policy(policy_state(self.agent.model, self.normalizer, cfg, space.low, space.high,
                                 task=state.task, epoch=state.epoch,
                                 total_steps=state.epoch * cfg.steps_per_epoch, config_hash=self.key),
                    self.folder.policies_dir / f"{name}.pt")

    def checkpoint(self) -> None:
        """Everything a resume needs, then the ``last`` snapshot and the status."""
        atomic_write_bytes(self.ckpt_path, self.checkpoint_bytes())
        self.checkpointed()

    def checkpoint_bytes(self) -> bytes:
        """The checkpoint of the state now, encoded (:func:`safecl.runfolder.encode_checkpoint`)."""
        return encode_checkpoint(self.state.to_checkpoint(self.key, self.log.text()))

    def checkpointed(self) -> None:
        """What follows a checkpoint: the ``last`` snapshot and the status."""
        cfg = self.cfg
        self.snapshot("last")
        write_status(self.out, "finished" if self.state.epoch == cfg.total_epochs else "running",
                     self.state.epoch, cfg.total_epochs, self.sittings)

    def keep_checkpoint(self) -> None:
        """A copy of the checkpoint just written, kept past later ones (``cfg.keep_checkpoint``)."""
        atomic_write_bytes(kept_checkpoint_path(self.out, self.state.epoch), self.ckpt_path.read_bytes())

    def save(self, row: dict[str, Any], stopping: bool) -> bool:
        """Record ``row``, then write what is due after its epoch (:meth:`record_epoch`,
        :meth:`checkpoint_due`); returns whether the run is finished."""
        self.record_epoch(row)
        if self.checkpoint_due(row, stopping):
            self.checkpoint()
        if row[C.EPOCH] == self.cfg.keep_checkpoint:
            self.keep_checkpoint()
        return row[C.EPOCH] == self.cfg.total_epochs

    def record_epoch(self, row: dict[str, Any]) -> None:
        """:meth:`record`, then the visit's snapshot at a visit's end."""
        self.record(row)
        if row[C.EPOCH] % self.cfg.epochs_per_task == 0:
            self.snapshot(snapshot_name(row[C.TASK_INDEX], row[C.TASK_NAME]))

    def checkpoint_due(self, row: dict[str, Any], stopping: bool) -> bool:
        """Whether a checkpoint follows ``row``'s epoch: at the run's end, a visit's end, every
        ``checkpoint_every`` epochs, at ``keep_checkpoint`` (kept, :meth:`keep_checkpoint`) and
        when the call is ``stopping``."""
        cfg, epoch = self.cfg, row[C.EPOCH]
        return (stopping or epoch == cfg.total_epochs or epoch % cfg.epochs_per_task == 0
                or epoch == cfg.keep_checkpoint or epoch % cfg.checkpoint_every == 0)

    def close(self) -> None:
        self.envs.close()
        self.eval_env.close()
        self.agent.close()
        if self.tb_log is not None:
            self.tb_log.close()


def _train_locked(cfg: TrainConfig, out: Path, options: TrainOptions) -> RunResult:
    """:func:`train` once the folder's lock is held: open the folder, build the run, then train
    epoch by epoch, snapshotting each visit's end and checkpointing as due."""
    stop_after_epochs, should_stop = options.stop_after_epochs, options.should_stop
    opened = open_run(cfg, out, options.resume, options.overwrite, run_config_document)
    if opened.finished:
        return RunResult(out, cfg.total_epochs, True)
    if should_stop is not None and should_stop():  # e.g. Ctrl-C during start-up: nothing to save
        return RunResult(out, opened.start_epoch, False)
    run = _Run(cfg, out, opened)
    start_epoch = run.state.epoch
    bar = None
    if options.progress_bar:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg.total_epochs, initial=start_epoch, unit="epoch",
                   desc=f"{cfg.robot}/{cfg.algo}/s{cfg.seed}", dynamic_ncols=True)
    try:
        for epochs_run, epoch in enumerate(range(start_epoch, cfg.total_epochs), start=1):
            row = run.epoch(epoch)
            stopping = (stop_after_epochs is not None and epochs_run >= stop_after_epochs) or (
                should_stop is not None and should_stop())
            done = run.save(row, stopping)
            if options.on_epoch is not None:
                options.on_epoch(row)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(task=row[C.TASK_NAME], ret=f"{row[C.RETURN]:.0f}",
                                cost=f"{row[C.COST]:.1f}",
                                sps=f"{cfg.steps_per_epoch / row[C.TIME_TOTAL]:.0f}")
            if stopping and not done:
                return RunResult(out, row[C.EPOCH], False)
    except NonFiniteLossError:
        status = run_status(out)
        write_status(out, "failed", status.get("epoch", 0), cfg.total_epochs)
        raise
    finally:
        if bar is not None:
            bar.close()
        run.close()
    return RunResult(out, cfg.total_epochs, True)
