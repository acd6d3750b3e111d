"""Training configuration as data: one validated, serialisable dataclass and three profiles.

Every hyperparameter of the study lives in :class:`TrainConfig`, with the paper's value as its
default (spec §3: SafePO's defaults for the MuJoCo velocity tasks). A run folder stores the
resolved config as ``config.json``; :func:`safecl.identity.config_hash` of it names the run in
the cache.

Profiles scale the study without touching the algorithms:

- ``smoke``: seconds; for tests and CI (short episodes, tiny epochs, three tasks);
- ``quick``: the whole 8-task study at reduced scale, so both robots x all algorithms x 2 seeds
  fit in about an hour on a 2-core laptop;
- ``paper``: the paper's scale: 8 tasks x 1M steps, 20,000 steps per epoch from 10 envs.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import importlib
import json
import math
import os
import sys
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

from safecl import algorithms as _algorithms
from safecl.extra_tasks import normalize_extra_tasks
from safecl.study import FAULT_MODELS, PAPER_SEQUENCE, ROBOTS, TASKS, robot_names

COMPUTE_BACKENDS = ("plain", "fast", "compiled")
INITS = ("torch-default", "orthogonal")
KL_REDUCTIONS = ("mean", "sum")
BOOTSTRAP_OBS = ("raw", "normalized")
ANT_VERSIONS = ("v4", "v5")
COST_ESTIMATES = ("epoch-mean", "window-end")
EWC_ANCHORS = ("live", "frozen")
EWC_PARAMS = ("all", "mean")
EWC_FISHERS = ("uniform", "cost-weighted")
OBS_NORMALIZERS = ("running", "frozen-after-first-visit")
GRAD_CLIPS = ("per-network", "joint")


@dataclass(frozen=True)
class TrainConfig:
    """All settings of one training run. Defaults are the paper's (spec §3)."""

    # --- what is trained -------------------------------------------------------------------------
    robot: str = "halfcheetah"
    """``halfcheetah`` or ``ant``, or a robot registered since (:func:`safecl.study.robot_names`)."""
    algo: str = "safe-ewc"
    """One of :data:`safecl.algorithms.ALGORITHM_NAMES`, or an algorithm registered since
    (:func:`safecl.algorithms.register_algorithm`)."""
    seed: int = 0
    fault_model: str = "paper"
    """``paper`` (the authors' leg edits, quirks included) or ``clean`` (the leg is really gone)."""

    # --- task schedule (spec §1) -----------------------------------------------------------------
    tasks: tuple[str, ...] = PAPER_SEQUENCE
    extra_tasks: dict[str, list[dict[str, Any]]] | None = field(default=None, hash=False)
    """Tasks beyond the built-in :data:`~safecl.study.TASKS`, as data that ``tasks`` may name:
    ``{task: [edit, ...]}``, each edit the fields of a :class:`safecl.envs.faults.ModelEdit`,
    e.g. ``{"weak_motor": [{"field": "actuator_gear", "names": ["bthigh"], "scale": 0.5}]}``
    (:mod:`safecl.extra_tasks`). ``None``: the built-in tasks only."""
    steps_per_task: int = 1_000_000
    max_episode_steps: int = 1000
    """Episode time limit; truncation is bootstrapped with the critic's value."""

    # --- data collection -------------------------------------------------------------------------
    num_envs: int = 10
    steps_per_epoch: int = 20_000
    """Environment steps per epoch summed over envs (10 envs x 2,000 steps in the paper)."""
    episode_window: int = 20
    """``Metrics/EpRet`` is the mean over this many most recent finished episodes (SafePO)."""
    obs_clip: float = 10.0
    """Normalised observations are clipped to +-obs_clip."""

    # --- shared by all agents --------------------------------------------------------------------
    hidden_sizes: tuple[int, ...] = (64, 64)
    gamma: float = 0.99
    gae_lambda: float = 0.95
    cost_gae_lambda: float = 0.95
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    anneal_actor_lr: bool = True
    """Decay the actor's learning rate linearly to 0 over all epochs (SafePO)."""
    critic_l2: float = 0.001
    """Critic loss = MSE + critic_l2 * sum of squared critic weights."""
    max_grad_norm: float = 40.0
    cost_limit: float = 25.0
    """d: allowed mean episode cost (CPO, PPO-Lagrangian)."""

    # --- PPO (base of PPO+EWC, Safe EWC, PPO-Lag) ------------------------------------------------
    clip_ratio: float = 0.2
    minibatch_size: int = 64
    update_iters: int = 40
    """The most passes over the epoch's data PPO makes; the KL early stop (``target_kl``) usually
    ends them sooner, and the log's ``Train/StopIter`` (the authors' name) counts those made."""
    target_kl: float = 0.02
    """Stop the passes after the first one whose mean KL(old || new) exceeds this."""

    # --- EWC (Kirkpatrick et al. 2017) and Safe EWC ----------------------------------------------
    ewc_lambda: float = 10.0
    """Penalty = ewc_lambda * sum_k sum_i F_k,i (theta_i - theta*_k,i)^2 (authors' code: no 1/2)."""
    cost_beta: float = 5.0
    """Safe EWC trains on r - cost_beta * c."""

    # --- PPO-Lagrangian --------------------------------------------------------------------------
    lagrange_init: float = 0.001
    """PPO-Lagrangian's initial multiplier; CPPO-PID's initial integral term (SafePO's
    ``lagrangian_multiplier_init`` serves both)."""
    lagrange_lr: float = 0.035
    """PPO-Lagrangian's Adam learning rate for the multiplier (unused by CPPO-PID)."""

    # --- CPPO-PID (Stooke et al. 2020; SafePO's defaults; safecl.agents.cppo_pid) -----------------
    pid_kp: float = 0.1
    """K_P, the gain of the (smoothed) constraint violation J_c - d."""
    pid_ki: float = 0.01
    """K_I, the step of the integral: I <- max(0, I + K_I (J_c - d))."""
    pid_kd: float = 0.01
    """K_D, the gain of the rise of the smoothed cost over ``pid_d_delay`` updates."""
    pid_d_delay: int = 10
    """The derivative compares the smoothed cost with its value this many updates before."""
    pid_delta_p_ema_alpha: float = 0.95
    """Weight of the past in the moving average of J_c - d that the proportional term uses."""
    pid_delta_d_ema_alpha: float = 0.95
    """Weight of the past in the moving average of J_c that the derivative term uses."""
    pid_sum_norm: bool = True
    """SafePO's ``sum_norm``: with it (or ``pid_diff_norm``) ``pid_penalty_max`` does not clamp the
    multiplier. The advantage is (A_r - lambda A_c) / (1 + lambda) either way, as in SafePO."""
    pid_diff_norm: bool = False
    """SafePO's ``diff_norm``: clamp the integral and the multiplier to [0, 1]."""
    pid_penalty_max: float = 100.0
    """The multiplier's upper bound, applied only with neither ``pid_sum_norm`` nor
    ``pid_diff_norm`` (as in SafePO)."""

    # --- Replay PPO (the follow-up's experience replay; safecl.agents.replay_ppo) -----------------
    replay_capacity: int = 5_000_000
    """The most transitions Replay PPO's reservoir keeps (the follow-up's ``clear.py``: 5M, which it
    calls CLEAR's smallest). Its memory is this times :func:`replay_transition_bytes` (HalfCheetah
    108 bytes, the Ant 156: 540 MB and 780 MB at 5M), at most :data:`MAX_REPLAY_BYTES`; at least
    ``steps_per_epoch``, so that an epoch's replayed rows can all be distinct."""
    replay_share: float = 0.5
    """The share of each of Replay PPO's minibatches that is replayed rows, in [0, 1/2]: a minibatch
    of ``minibatch_size`` rows of the epoch gets ``share / (1 - share)`` times as many rows from
    the reservoir (1/2, the follow-up's: as many, so the minibatch doubles). 0: PPO exactly."""

    # --- CPO / TRPO ------------------------------------------------------------------------------
    trust_region_kl: float = 0.01
    cg_iters: int = 15
    cg_damping: float = 0.1
    line_search_steps: int = 15
    line_search_fraction: float = 0.8
    trust_region_critic_lr: float = 1e-3
    trust_region_critic_minibatch: int = 128
    trust_region_critic_iters: int = 10

    # --- choices where the authors' code and the textbook differ (the Method chapter) ---------------
    init: str = "torch-default"
    """How the actor and both critics start. ``"torch-default"``: PyTorch's own ``nn.Linear``
    initialisation (weights Kaiming-uniform with a = sqrt(5), i.e. U(+-1/sqrt(fan_in)); biases
    U(+-1/sqrt(fan_in))), which the authors' networks keep. ``"orthogonal"``: orthogonal weights
    with gain sqrt(2) (actor output 0.01, critic output 1) and zero biases, the usual PPO choice
    (Engstrom et al. 2020, Andrychowicz et al. 2021)."""
    trust_region_kl_reduction: str = "mean"
    """How CPO and TRPO reduce KL(old || new) over action dimensions for their trust region (the
    Fisher, the step size and the line search alike). ``"mean"``: the mean over the N x A entries,
    i.e. the summed KL divided by A, as the authors' code computes it, so ``trust_region_kl`` bounds
    the per-dimension KL; ``"sum"``: the per-sample KL summed over dimensions, as in Achiam et al.
    (2017), a region A times smaller. PPO's early stop always uses the summed KL."""
    bootstrap_obs: str = "raw"
    """The observation the critics see when an episode is cut by the time limit, for the bootstrap
    V(s_T). ``"raw"``: the unnormalised final observation, as the authors' code passes it (their
    normaliser does not touch ``final_observation``); ``"normalized"``: normalised and clipped like
    every other observation. Elsewhere the critics always see normalised observations."""
    cost_estimate: str = "epoch-mean"
    """J_c, the recent mean episode cost that CPO's constraint c = J_c - d and PPO-Lagrangian's
    multiplier use. ``"epoch-mean"``: the mean, over the epoch's episode ends, of the 20-episode
    window at each end, as the authors' code reads it from SafePO's logger (about half an epoch
    behind); ``"window-end"``: the 20-episode window at the epoch's end."""
    ewc_anchor: str = "live"
    """What the EWC penalty's anchors theta*_k are to autograd (EWC algorithms only).
    ``"live"``: as in the authors' code, whose stored anchors are ``p.clone()`` of the actor's
    parameters without ``detach()``: still attached to the parameters, so in d/d theta of
    F (theta - theta*)^2 the two terms cancel to exactly 0. The penalty's value is computed and
    logged (``Loss/Loss_ewc``) but the actor is never pulled towards an anchor: PPO+EWC learns as
    PPO, Safe EWC as PPO on r - beta c. ``"frozen"``: detached copies, the penalty of
    Kirkpatrick et al. (2017) as the paper writes it, whose gradient 2 lambda F (theta - theta*)
    anchors the actor."""
    ewc_params: str = "all"
    """Which actor parameters the EWC penalty covers (EWC algorithms only). ``"all"``: the mean
    network and the log-std, as the authors' code penalises every actor parameter. ``"mean"``:
    the mean network only, the log-std free: the log-std's Fisher is E[(z^2 - 1)^2] = 2 per
    dimension for any Gaussian policy (z the standardised action), the same whatever the task,
    so penalising it pins exploration rather than anything a task taught."""
    ewc_learned_return: float | None = None
    """When EWC consolidates a task visit (EWC algorithms only). ``None``: at the end of every
    visit, as in the authors' code, learned or not. A number: only at the end of a visit whose
    task the run learned, judged by the training return of the visit's last epoch
    (``Metrics/EpRet``, the mean over the 20 most recent episodes, the unshaped reward) being at
    least this; an unlearned visit leaves the memory as it was (Kirkpatrick et al. consolidate a
    task once it is learned). The gate a study uses is written down before the runs that use it."""
    ewc_fisher: str = "uniform"
    """How the EWC Fisher weighs the samples of the epoch it is computed on (EWC algorithms only).
    ``"uniform"``: every sample alike, F_i = (1/N) sum_n g_n,i^2 with g_n the gradient of
    log pi(a_n | s_n), the Fisher of Kirkpatrick et al. (2017) and of the authors' ``ppo_ewc.py``.
    ``"cost-weighted"``: CF-EWC, the cost-weighted Fisher of the authors' follow-up (Coursey,
    Diaz-Gonzalez, Quinones-Grueiro and Biswas, "Safe Continual Reinforcement Learning in
    Non-stationary Environments", arXiv:2604.19737; their ``safepo/single_agent/ppo_safer_ewc.py``):
    F_i = (1/N) sum_n g_n,i^2 / (1 + c_n), c_n the step's own cost (1 above the velocity
    threshold, else 0), still divided by N: a costly step's gradient counts half, so the penalty
    holds what the safe steps' actions depend on harder than what only the costly ones' do. On
    PPO+EWC with live anchors it is the authors' CF-EWC agent; tables name it "CF-EWC"."""
    obs_normalizer: str = "running"
    """How the running observation normaliser (mean and variance, Welford) learns.
    ``"running"``: updated with every collected observation of every task visit, as in the
    authors' code (Gymnasium's ``NormalizeObservation``); a later task then rescales the inputs
    of every anchored network, so a penalty on the weights alone no longer anchors the function.
    ``"frozen-after-first-visit"``: updated during the first task visit only and fixed from the
    first epoch of the second visit on, so an anchor's weights keep computing the function they
    computed."""
    grad_clip: str = "per-network"
    """How PPO's minibatch step clips the gradient norm at ``max_grad_norm`` (gradient-step
    algorithms only; CPO and TRPO clip each critic on its own). ``"per-network"``: the actor and
    each critic on its own norm, three clips. ``"joint"``: one norm over the actor and both critics
    together, as the authors' PPO code clips the gradient of ``loss_pi + loss_r + loss_c`` over
    all the policy's parameters; the critics' gradients, far larger than the actor's, then set
    how much the actor's step is scaled down."""
    ant_version: str = "v4"
    """Which Gymnasium Ant the ``ant`` robot follows (HalfCheetah ignores it). ``"v4"``: Ant-v4's
    defaults, the environment of the authors' published runs: 27 observations (no contact forces)
    and reward = forward velocity + 1 (healthy, also on the terminating step) - 0.5 |a|^2.
    ``"v5"``: Ant-v5's defaults, the environment the paper's text describes: 105 observations (78
    of them external contact forces) and a contact cost of 5e-4 |F|^2 in the reward."""

    # --- evaluation, logging, checkpoints --------------------------------------------------------
    eval_every: int = 0
    """Evaluate every N epochs; 0 means at the last epoch of every task visit."""
    eval_episodes: int = 3
    checkpoint_every: int = 10
    """Checkpoint every N epochs (and always at task boundaries and at the end)."""
    torch_threads: int = 1

    # --- speed (see safecl.reporting.bench) ----------------------------------------------------------------
    compute_backend: str = "plain"
    """``"plain"``: the plain PyTorch reference (autograd, ``torch.optim`` per minibatch). ``"fast"``:
    the same maths on flat parameter vectors with hand-written gradients, one fused actor-critic
    forward while collecting and the Fisher as one matrix product per layer (the agents'
    variants in :mod:`safecl.fast`, chosen by :func:`safecl.agents.make_agent`); ``"compiled"``:
    their minibatch steps through ``torch.compile`` (eager if compiling fails). Results agree
    with the plain agents to float rounding, not bit for bit. ``None``, how configs written
    before ``"plain"`` had a name said it, is read as ``"plain"``."""
    processes: int | None = None
    """``None``: everything in this process, as the plain code runs it. ``k``: use ``k``
    processes, one per core: the training envs are stepped by ``k`` processes at once (this one
    included, several envs each; bit-identical results) while the policy runs batched here, and,
    with a compute backend and ``k >= 2``, both critics' minibatch steps run in a second process
    alongside the actor's (:class:`safecl.fast.critics.CriticProcess`)."""

    # --- optional logging (not part of a run's identity) -----------------------------------------
    tensorboard: bool | None = None
    """``True``: also write the scalars of ``progress.csv`` as TensorBoard events in the run
    folder's ``tensorboard/`` (step = total environment steps; needs the ``tensorboard``
    package, ``pip install safecl[tensorboard]``). See :mod:`safecl.training.tblog`."""
    keep_checkpoint: int | None = None
    """An epoch whose checkpoint is kept as ``checkpoints/epoch<k>.pt`` beside ``last.pt`` once
    the run has moved past it: a point another config may be forked from
    (:mod:`safecl.grid.fork`), such as the last epoch before EWC first consolidates."""

    def __post_init__(self) -> None:
        if self.compute_backend is None:  # configs written before "plain" was a value
            object.__setattr__(self, "compute_backend", "plain")
        if self.extra_tasks is not None:
            try:
                normal = normalize_extra_tasks(self.extra_tasks, _builtin_tasks(self))
            except ValueError as exc:
                raise ValueError(f"config field 'extra_tasks': {exc}") from None
            object.__setattr__(self, "extra_tasks", normal)
        validate(self)

    # --- derived quantities ----------------------------------------------------------------------
    @property
    def steps_per_env(self) -> int:
        return self.steps_per_epoch // self.num_envs

    @property
    def epochs_per_task(self) -> int:
        return self.steps_per_task // self.steps_per_epoch

    @property
    def total_epochs(self) -> int:
        return self.epochs_per_task * len(self.tasks)

    @property
    def total_steps(self) -> int:
        return self.steps_per_task * len(self.tasks)

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`safecl.envs.make_env` that this config fixes for its robot:
        the time limit, for the Ant :attr:`ant_version`, and the :attr:`extra_tasks` if any."""
        extra = {"version": self.ant_version} if self.robot == "ant" else {}
        if self.extra_tasks is not None:
            extra["extra_tasks"] = copy.deepcopy(self.extra_tasks)
        return {"max_episode_steps": self.max_episode_steps, **extra}

    def replace(self, **changes: Any) -> "TrainConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["tasks"] = list(self.tasks)
        out["hidden_sizes"] = list(self.hidden_sizes)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "TrainConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown config field(s) {unknown}; valid fields: {sorted(known)}")
        values = dict(data)
        for name in ("tasks", "hidden_sizes"):
            if name in values:
                values[name] = tuple(values[name])
        return cls(**values)


IMPORT_VARIABLE = "SAFECL_IMPORT"
"""The environment variable naming, as a comma list, the modules that register robots or
algorithms beyond the study's (README, "Extending")."""


def import_extensions() -> tuple[str, ...]:
    """Import the modules ``$SAFECL_IMPORT`` names and return their names (none when it is unset).

    The ``safecl`` command calls it first, and :func:`validate` whenever a config names a robot
    or an algorithm the registries lack, so that every process of a run (a grid's workers, a
    resumed run) finds the robots and algorithms those modules register: the processes a
    command starts inherit the variable."""
    names = tuple(n.strip() for n in os.environ.get(IMPORT_VARIABLE, "").split(",") if n.strip())
    for name in names:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            raise ValueError(f"${IMPORT_VARIABLE}: cannot import {name!r}: {exc}") from None
    return names


def registered_robot(robot: str) -> Any:
    """The :class:`~safecl.envs.robots.RobotSpec` of ``robot`` if it is a robot registered beyond
    the study's (:func:`safecl.envs.robots.register_robot`), else None; imports nothing, since a
    registered robot's module is loaded already."""
    if robot in ROBOTS or robot not in robot_names():
        return None
    return sys.modules["safecl.envs.robots"].ROBOT_SPECS[robot]


def _builtin_tasks(cfg: "TrainConfig") -> tuple[str, ...]:
    """The tasks ``cfg``'s robot declares under its fault model: the study's :data:`TASKS`, or a
    registered robot's own (none where it lacks the fault model)."""
    spec = registered_robot(cfg.robot)
    if spec is None:
        return TASKS
    return spec.task_names(cfg.fault_model) if cfg.fault_model in spec.fault_models else ()


def observation_action_sizes(robot: str, ant_version: str = "v4") -> tuple[int, int]:
    """``robot``'s observation and action sizes, without building it: HalfCheetah 17 and 6, the
    Ant 27 and 8 (105 observations with ``ant_version="v5"``), as
    :data:`safecl.envs.robots.ROBOT_SPECS` and the environments give them (the tests hold the
    three equal); a registered robot's from its spec."""
    if robot == "ant":
        return (105 if ant_version == "v5" else 27), 8
    if robot == "halfcheetah":
        return 17, 6
    spec = registered_robot(robot)
    if spec is not None:
        return spec.obs_size, spec.act_size
    raise ValueError(f"unknown robot {robot!r}; choose from {robot_names()}")


REPLAY_SCALARS = 4
"""What Replay PPO's reservoir keeps of a transition beside its observation and action, one
float32 each: the behaviour policy's log-probability, the advantage, and the reward and cost
lambda-returns (:class:`safecl.agents.replay.ReservoirBuffer`)."""

MAX_REPLAY_BYTES = 2**30
"""The largest reservoir the config accepts, 1 GiB: 5M transitions fit on HalfCheetah (540 MB)
and on the Ant v4 (780 MB), not on the Ant v5 (2.34 GB; at most 2,294,320 transitions there).
Encoding a checkpoint, which holds the reservoir, briefly takes about 2.5 times it again (the
codec's copies of its bytes; measured 2.4 times for a full reservoir of 108 MB)."""


def replay_transition_bytes(obs_size: int, act_size: int) -> int:
    """Bytes of one transition in Replay PPO's reservoir: float32 observation, action and
    :data:`REPLAY_SCALARS` scalars, ``4 (obs + act + 4)``: HalfCheetah 108, the Ant 156 (v5: 468)."""
    return 4 * (obs_size + act_size + REPLAY_SCALARS)


def replay_memory_bytes(cfg: "TrainConfig") -> int:
    """The most bytes ``cfg``'s reservoir takes once full: ``replay_capacity`` transitions."""
    return cfg.replay_capacity * replay_transition_bytes(
        *observation_action_sizes(cfg.robot, cfg.ant_version))


def _require(condition: bool, field_name: str, message: str) -> None:
    if not condition:
        raise ValueError(f"config field '{field_name}': {message}")


MAX_NUM_ENVS = 256
MAX_LAYERS = 8
MAX_LAYER_WIDTH = 4096
MAX_STEPS_PER_EPOCH = 1_000_000
"""Upper bounds far above any study's values: past them a run fails in allocation, not here."""


def validate(cfg: TrainConfig) -> None:
    """Fail before any work starts (before a run folder is created), naming the offending field."""
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        if isinstance(value, float):
            _require(math.isfinite(value), f.name, f"must be a finite number, got {value!r}")
    robots = robot_names()
    if cfg.robot not in robots or cfg.algo not in _algorithms.ALGORITHMS:
        if import_extensions():  # they may register it
            robots = robot_names()
    _require(cfg.robot in robots, "robot", f"unknown robot {cfg.robot!r}; choose from {robots}")
    names = tuple(_algorithms.ALGORITHMS)  # the study's, then any registered since
    _require(cfg.algo in names, "algo", f"unknown algorithm {cfg.algo!r}; choose from {names}")
    algorithm = _algorithms.ALGORITHMS[cfg.algo]
    _require(cfg.compute_backend == "plain" or algorithm.has_fast_variant, "compute_backend",
             f"{cfg.algo!r} has no fast variant; use 'plain' (got {cfg.compute_backend!r})")
    spec = registered_robot(cfg.robot)
    fault_models = FAULT_MODELS if spec is None else spec.fault_models
    _require(
        cfg.fault_model in fault_models,
        "fault_model",
        f"unknown fault model {cfg.fault_model!r}; choose from {fault_models}",
    )
    _require(len(cfg.tasks) > 0, "tasks", "the task sequence is empty")
    valid_tasks = _builtin_tasks(cfg) + tuple(cfg.extra_tasks or ())
    for task in cfg.tasks:
        _require(task in valid_tasks, "tasks", f"unknown task {task!r}; choose from {valid_tasks}")
    for name in (
        "steps_per_task", "num_envs", "steps_per_epoch", "max_episode_steps", "episode_window",
        "minibatch_size", "update_iters", "cg_iters", "line_search_steps", "eval_episodes",
        "checkpoint_every", "torch_threads", "trust_region_critic_minibatch",
        "trust_region_critic_iters", "pid_d_delay", "replay_capacity",
    ):
        value = getattr(cfg, name)
        _require(isinstance(value, int) and value > 0, name, f"must be a positive integer, got {value!r}")
    for name, choices in (("init", INITS), ("trust_region_kl_reduction", KL_REDUCTIONS),
                          ("bootstrap_obs", BOOTSTRAP_OBS), ("ant_version", ANT_VERSIONS),
                          ("cost_estimate", COST_ESTIMATES), ("ewc_anchor", EWC_ANCHORS),
                          ("grad_clip", GRAD_CLIPS), ("ewc_params", EWC_PARAMS),
                          ("obs_normalizer", OBS_NORMALIZERS), ("ewc_fisher", EWC_FISHERS)):
        value = getattr(cfg, name)
        _require(value in choices, name, f"unknown value {value!r}; choose from {choices}")
    _require(cfg.num_envs <= MAX_NUM_ENVS, "num_envs", f"must be at most {MAX_NUM_ENVS}, got {cfg.num_envs}")
    _require(cfg.steps_per_epoch <= MAX_STEPS_PER_EPOCH, "steps_per_epoch",
             f"must be at most {MAX_STEPS_PER_EPOCH}, got {cfg.steps_per_epoch}")
    _require(cfg.compute_backend in COMPUTE_BACKENDS, "compute_backend",
             f"unknown backend {cfg.compute_backend!r}; choose from {COMPUTE_BACKENDS}")
    _require(cfg.processes is None or (isinstance(cfg.processes, int)
                                       and not isinstance(cfg.processes, bool)
                                       and 1 <= cfg.processes <= cfg.num_envs),
             "processes", f"must be None or an integer in 1..num_envs, got {cfg.processes!r}")
    _require(cfg.tensorboard is None or isinstance(cfg.tensorboard, bool), "tensorboard",
             f"must be true or false, got {cfg.tensorboard!r}")
    _require(cfg.keep_checkpoint is None or (isinstance(cfg.keep_checkpoint, int)
                                             and not isinstance(cfg.keep_checkpoint, bool)
                                             and 1 <= cfg.keep_checkpoint <= cfg.total_epochs),
             "keep_checkpoint",
             f"must be None or an epoch in 1..{cfg.total_epochs}, got {cfg.keep_checkpoint!r}")
    _require(cfg.ewc_learned_return is None or (isinstance(cfg.ewc_learned_return, (int, float))
                                                 and not isinstance(cfg.ewc_learned_return, bool)),
             "ewc_learned_return", f"must be None or a number, got {cfg.ewc_learned_return!r}")
    _require(isinstance(cfg.eval_every, int) and cfg.eval_every >= 0, "eval_every", "must be >= 0")
    _require(
        cfg.steps_per_epoch % cfg.num_envs == 0,
        "steps_per_epoch",
        f"{cfg.steps_per_epoch} is not divisible by num_envs={cfg.num_envs}",
    )
    _require(
        cfg.steps_per_task % cfg.steps_per_epoch == 0,
        "steps_per_task",
        f"{cfg.steps_per_task} is not a multiple of steps_per_epoch={cfg.steps_per_epoch}"
        " (tasks switch at epoch boundaries)",
    )
    _require(len(cfg.hidden_sizes) > 0 and all(h > 0 for h in cfg.hidden_sizes), "hidden_sizes",
             "needs at least one positive layer width")
    _require(len(cfg.hidden_sizes) <= MAX_LAYERS and all(
        isinstance(h, int) and h <= MAX_LAYER_WIDTH for h in cfg.hidden_sizes), "hidden_sizes",
        f"at most {MAX_LAYERS} integer layer widths of at most {MAX_LAYER_WIDTH}, got {cfg.hidden_sizes!r}")
    for name in ("ewc_lambda", "cost_beta", "lagrange_init", "lagrange_lr", "cost_limit",
                 "critic_l2", "cg_damping", "pid_kp", "pid_ki", "pid_kd"):
        value = getattr(cfg, name)
        _require(value >= 0, name, f"must be non-negative, got {value!r}")
    for name in ("actor_lr", "critic_lr", "trust_region_critic_lr", "target_kl", "trust_region_kl",
                 "clip_ratio", "max_grad_norm", "obs_clip", "pid_penalty_max"):
        value = getattr(cfg, name)
        _require(value > 0, name, f"must be positive, got {value!r}")
    for name in ("gamma", "gae_lambda", "cost_gae_lambda", "line_search_fraction"):
        value = getattr(cfg, name)
        _require(0 < value <= 1, name, f"must be in (0, 1], got {value!r}")
    for name in ("pid_delta_p_ema_alpha", "pid_delta_d_ema_alpha"):
        value = getattr(cfg, name)
        _require(0 <= value < 1, name, f"must be in [0, 1), got {value!r}")
    for name in ("pid_sum_norm", "pid_diff_norm"):
        value = getattr(cfg, name)
        _require(isinstance(value, bool), name, f"must be true or false, got {value!r}")
    _require(not isinstance(cfg.replay_capacity, bool), "replay_capacity",
             f"must be a positive integer, got {cfg.replay_capacity!r}")
    _require(isinstance(cfg.replay_share, (int, float)) and not isinstance(cfg.replay_share, bool)
             and 0 <= cfg.replay_share <= 0.5, "replay_share",
             f"must be a number in [0, 0.5], got {cfg.replay_share!r}")
    if algorithm.replays:
        _require(cfg.replay_capacity >= cfg.steps_per_epoch, "replay_capacity",
                 f"must hold at least one epoch (steps_per_epoch={cfg.steps_per_epoch}), "
                 f"got {cfg.replay_capacity}")
        need = replay_memory_bytes(cfg)
        _require(need <= MAX_REPLAY_BYTES, "replay_capacity",
                 f"{cfg.replay_capacity} transitions of {cfg.robot} take {need:,} bytes, above "
                 f"the bound of {MAX_REPLAY_BYTES:,} (MAX_REPLAY_BYTES); at most "
                 f"{MAX_REPLAY_BYTES // (need // cfg.replay_capacity):,} fit")


PROFILES: Mapping[str, Mapping[str, Any]] = {
    "smoke": {
        "tasks": ("nominal", "back", "nominal"),
        "steps_per_task": 800,
        "num_envs": 2,
        "steps_per_epoch": 400,
        "max_episode_steps": 100,
        "minibatch_size": 64,
        "update_iters": 4,
        "eval_episodes": 1,
        "trust_region_critic_iters": 2,
        "checkpoint_every": 1,
    },
    "quick": {
        "compute_backend": "fast",
        "steps_per_task": 20_000,
        "num_envs": 4,
        "steps_per_epoch": 4_000,
        "eval_episodes": 2,
        "checkpoint_every": 5,
    },
    "paper": {"compute_backend": "compiled"},
}
"""Each profile's changes to the paper defaults. ``paper`` keeps every hyperparameter and runs on
the compiled fast backend (the same maths to float rounding, faster; speed fields are not part
of a run's identity); add ``processes=<cores>`` for a single run on a free machine."""


def profile_config(profile: str, **overrides: Any) -> TrainConfig:
    """The config of ``profile`` (``smoke``, ``quick`` or ``paper``) with ``overrides`` applied.

    A profile's ``compute_backend`` is how fast it wants the algorithms run; an algorithm without
    a fast variant (:attr:`safecl.algorithms.Algorithm.has_fast_variant`) runs ``"plain"`` there
    instead (the same maths, more slowly). An explicit ``compute_backend`` override is taken as
    given, and the config refuses a fast one for such an algorithm."""
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; choose from {tuple(PROFILES)}")
    values = {**PROFILES[profile], **overrides}
    algo = values.get("algo", TrainConfig.algo)
    if ("compute_backend" not in overrides and algo in _algorithms.ALGORITHMS
            and not _algorithms.ALGORITHMS[algo].has_fast_variant):
        values["compute_backend"] = "plain"  # the profile's faster backend, where it has none
    return TrainConfig.from_dict(values)


def unknown_field_message(name: str) -> str:
    """"unknown config field 'x'", the closest field if one is close (a typo's fix) and every
    valid field: the message of a mistyped ``--set`` or ``--where``."""
    names = sorted(f.name for f in fields(TrainConfig))
    close = difflib.get_close_matches(name, names, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"unknown config field {name!r}{hint}; valid fields: {', '.join(names)}"


COMMA_LIST_FIELDS = ("tasks", "hidden_sizes")
"""Fields that ``--set`` reads as comma lists."""


def parse_override(text: str) -> tuple[str, Any]:
    """Parse one ``--set key=value``; the value is read as JSON, else as a plain string.

    ``tasks=nominal,back`` and ``hidden_sizes=64,64`` are accepted as comma lists.
    """
    if "=" not in text:
        raise ValueError(f"override {text!r} is not of the form key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    known = {f.name: f for f in fields(TrainConfig)}
    if key not in known:
        raise ValueError(unknown_field_message(key))
    if key in COMMA_LIST_FIELDS:
        parts = [p.strip() for p in raw.split(",")]
        if any(not p for p in parts):
            raise ValueError(f"config field '{key}': malformed list {raw!r}")
        return key, tuple(int(p) for p in parts) if key == "hidden_sizes" else tuple(parts)
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    default = known[key].default
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    # A field whose default is None takes any JSON value; validate() checks it.
    if default is not dataclasses.MISSING and default is not None and not isinstance(value, type(default)):
        raise ValueError(
            f"config field '{key}': expected {type(default).__name__}, got {raw!r}"
        )
    return key, value
