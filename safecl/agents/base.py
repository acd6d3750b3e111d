"""What every agent shares: networks, critic training, the EWC hook, and the agent interface.

The training loop (:mod:`safecl.train`) talks to an agent through four calls only:

- ``agent.model.step(obs, generator)``: batched action sampling while collecting;
- ``agent.learning_reward(reward, cost)``: the reward the agent learns from (Safe EWC shapes it);
- ``agent.update(batch, progress)``: one epoch's update, returning log values;
- ``agent.on_task_end(task, batch)``: the learner is told a task visit ended (EWC consolidates).

Algorithms differ in :meth:`Agent.update` only, and usually in one hook of it (PPO-Lag overrides
PPO's advantage; CPO replaces the first-order actor step by a trust-region step).
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import traceback
import warnings
import weakref
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable, Iterator, Sequence

import numpy as np
import torch
from torch import nn

from safecl._processes import helper_process_setup, join_or_terminate
from safecl.agents.buffer import RolloutBatch
from safecl.agents.ewc import EWC, diagonal_fisher, diagonal_fisher_by_layers
from safecl.agents.networks import (
    ActorCritic,
    Critic,
    FlatLayout,
    StackedMLP,
    stacked_mlp_backward,
    stacked_mlp_forward,
    unflatten,
)
from safecl.config import TrainConfig


@dataclass(frozen=True)
class UpdateProgress:
    """Where the run is when an update happens: 0-based epoch out of ``total_epochs``."""

    epoch: int
    total_epochs: int


def critic_loss(critic: Critic, obs: torch.Tensor, target: torch.Tensor, l2: float) -> torch.Tensor:
    """MSE to the lambda-return plus ``l2`` times the sum of squared weights (spec §3)."""
    return ((critic(obs) - target) ** 2).mean() + l2 * critic.l2()


def clip_and_step(module: nn.Module, optimizer: torch.optim.Optimizer, max_norm: float) -> None:
    nn.utils.clip_grad_norm_(module.parameters(), max_norm)
    optimizer.step()


class Agent:
    """Base of all agents: holds the networks, an optional EWC component and the critics' Adam."""

    def __init__(
        self, cfg: TrainConfig, obs_dim: int, act_dim: int, ewc: EWC | None = None,
        critic_lr: float | None = None, critic_minibatch: int | None = None,
    ) -> None:
        self.cfg = cfg
        torch.manual_seed(cfg.seed)
        self.model = ActorCritic(obs_dim, act_dim, cfg.hidden_sizes, cfg.init)
        self.ewc = ewc
        lr = cfg.critic_lr if critic_lr is None else critic_lr
        self.reward_critic_opt = torch.optim.Adam(self.model.reward_critic.parameters(), lr=lr)
        self.cost_critic_opt = torch.optim.Adam(self.model.cost_critic.parameters(), lr=lr)
        self.generator = torch.Generator().manual_seed(cfg.seed + 1)
        """Draws minibatch permutations; its state is checkpointed."""
        self.critic_pair = (
            CriticPair(self.model, (self.reward_critic_opt, self.cost_critic_opt), cfg,
                       critic_minibatch or cfg.minibatch_size)
            if cfg.compute_backend is not None else None
        )
        """The fast path's view of both critics (``None`` on the plain path)."""

    # --- hooks ----------------------------------------------------------------------------------
    def learning_reward(self, reward: torch.Tensor, cost: torch.Tensor) -> torch.Tensor:
        """The reward whose advantage the agent maximises: the task reward unless overridden."""
        return reward

    def update(self, batch: RolloutBatch, progress: UpdateProgress) -> dict[str, float]:
        raise NotImplementedError

    def on_task_end(self, task: str, batch: RolloutBatch) -> None:
        """A task visit ended: EWC stores the Fisher of this epoch's samples under ``task``."""
        if self.ewc is not None:
            fisher = diagonal_fisher if self.cfg.compute_backend is None else diagonal_fisher_by_layers
            self.ewc.consolidate(task, self.model.actor, batch.obs, batch.act, fisher)

    # --- shared pieces --------------------------------------------------------------------------
    def ewc_penalty(self) -> torch.Tensor:
        return self.ewc.penalty(self.model.actor) if self.ewc is not None else torch.zeros(())

    def minibatches(self, n: int, size: int) -> list[torch.Tensor]:
        perm = torch.randperm(n, generator=self.generator)
        return [perm[i : i + size] for i in range(0, n, size)]

    def critic_step(self, batch: RolloutBatch, idx: torch.Tensor) -> tuple[float, float]:
        """One Adam step of both critics on minibatch ``idx``; returns their losses."""
        obs = batch.obs[idx]
        loss_r = critic_loss(self.model.reward_critic, obs, batch.ret_r[idx], self.cfg.critic_l2)
        loss_c = critic_loss(self.model.cost_critic, obs, batch.ret_c[idx], self.cfg.critic_l2)
        self.reward_critic_opt.zero_grad()
        self.cost_critic_opt.zero_grad()
        (loss_r + loss_c).backward()
        clip_and_step(self.model.reward_critic, self.reward_critic_opt, self.cfg.max_grad_norm)
        clip_and_step(self.model.cost_critic, self.cost_critic_opt, self.cfg.max_grad_norm)
        return loss_r.item(), loss_c.item()

    def close(self) -> None:
        """Stop the fast path's helper process, if any (the training loop calls this at the end)."""
        if self.critic_pair is not None:
            self.critic_pair.close()

    # --- checkpointing --------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {
            "model": self.model.state_dict(),
            "reward_critic_opt": self.reward_critic_opt.state_dict(),
            "cost_critic_opt": self.cost_critic_opt.state_dict(),
            "generator": self.generator.get_state(),
            "ewc": self.ewc.state_dict() if self.ewc is not None else None,
        }

    def load_state_dict(self, state: dict) -> None:
        self.model.load_state_dict(state["model"])
        self.reward_critic_opt.load_state_dict(state["reward_critic_opt"])
        self.cost_critic_opt.load_state_dict(state["cost_critic_opt"])
        self.generator.set_state(state["generator"])
        if self.ewc is not None:
            self.ewc.load_state_dict(state["ewc"])


def gaussian_kl(
    old_mean: torch.Tensor, old_log_std: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor
) -> torch.Tensor:
    """Per-sample KL(old || new) of diagonal Gaussians, summed over action dimensions.

    KL = sum_j [ log(s_j/s0_j) + (s0_j^2 + (m0_j - m_j)^2) / (2 s_j^2) - 1/2 ].
    """
    var, old_var = (2 * log_std).exp(), (2 * old_log_std).exp()
    kl = log_std - old_log_std + (old_var + (old_mean - mean) ** 2) / (2 * var) - 0.5
    return kl.sum(-1)


# --- the fast path's shared pieces (TrainConfig.compute_backend) --------------------------------


@contextlib.contextmanager
def subnormals_flushed(enabled: bool = True) -> Iterator[None]:
    """Within the block, float arithmetic of this thread treats subnormal numbers as zero.

    Adam's second moments of parameters whose gradients vanish (the Ant's first-layer weights of
    its 84 mostly-zero contact-force inputs) decay by beta2 = 0.999 a step through the subnormal
    range (below 1.2e-38 in float32), which takes about 16,000 steps, and every operation on a
    subnormal costs the CPU tens of times an ordinary one: on the Ant this doubled the critics'
    minibatch step. Flushed, such a value becomes 0, which changes nothing a float32 parameter can
    show: sqrt(v) + eps is eps either way, and a step of lr * m / eps with |m| < 1.2e-38 is below
    a float32 parameter's resolution. The fast path wraps its updates in this block (the plain
    reference does not, nor does the physics, which runs outside it); where the CPU has no such
    mode (``torch.set_flush_denormal`` returns False) nothing changes.
    """
    if not enabled:
        yield
        return
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


class FlatAdam:
    """A group of parameters and their Adam moments as three flat vectors, plus the step count.

    The modules and their ``torch.optim.Adam`` optimisers stay the owners of record, so checkpoints
    look the same whichever path trained them: :meth:`load` copies parameters and moments in
    before an update, :meth:`store` copies them back after it. ``slots`` says where each parameter
    goes: ``(optimizer, parameter, tensor index in layout, network index)``. All parameters of
    the group must have taken the same number of Adam steps (they do: every step updates all).
    """

    def __init__(
        self, layout: FlatLayout, slots: Sequence[tuple[torch.optim.Optimizer, nn.Parameter, int, int]]
    ) -> None:
        self.layout = layout
        self.slots = list(slots)
        self.theta = torch.zeros(layout.size)
        self.exp_avg = torch.zeros(layout.size)
        self.exp_avg_sq = torch.zeros(layout.size)
        self.step = 0
        groups = {id(g): g for opt, *_ in self.slots for g in opt.param_groups}.values()
        settings = {(tuple(g["betas"]), g["eps"]) for g in groups}
        if len(settings) != 1 or any(g["weight_decay"] or g["amsgrad"] or g["maximize"] for g in groups):
            raise ValueError("the fast path supports plain Adam with one (betas, eps) per group only")
        (self.betas, self.eps), = settings

    def _slot_views(self, flat: torch.Tensor) -> list[torch.Tensor]:
        views = self.layout.views(flat)
        return [views[index][net] for _, _, index, net in self.slots]

    def load(self) -> None:
        """Copy parameters, moments and step count from the modules and optimisers."""
        steps = set()
        for (opt, param, _, _), value, m, v in zip(
            self.slots, self._slot_views(self.theta), self._slot_views(self.exp_avg),
            self._slot_views(self.exp_avg_sq),
        ):
            value.copy_(param.detach())
            state = opt.state.get(param)
            if state:
                m.copy_(state["exp_avg"])
                v.copy_(state["exp_avg_sq"])
                steps.add(int(state["step"]))
            else:
                m.zero_()
                v.zero_()
                steps.add(0)
        if len(steps) != 1:
            raise ValueError(f"parameters of one flat group took different numbers of steps: {steps}")
        self.step = steps.pop()

    def store(self) -> None:
        """Copy parameters, moments and step count back, in the optimisers' own state format."""
        for opt in {id(opt): opt for opt, *_ in self.slots}.values():
            for param in (p for group in opt.param_groups for p in group["params"]):
                if not opt.state.get(param):  # created as Adam's first step does, in its order
                    opt.state[param] = {"step": torch.tensor(0.0),
                                        "exp_avg": torch.zeros_like(param),
                                        "exp_avg_sq": torch.zeros_like(param)}
        with torch.no_grad():
            for (opt, param, _, _), value, m, v in zip(
                self.slots, self._slot_views(self.theta), self._slot_views(self.exp_avg),
                self._slot_views(self.exp_avg_sq),
            ):
                param.copy_(value)
                state = opt.state[param]
                state["exp_avg"].copy_(m)
                state["exp_avg_sq"].copy_(v)
                state["step"].fill_(float(self.step))

    def lr(self) -> float:
        """The learning rate of the group (one for all its optimisers)."""
        rates = {g["lr"] for opt, *_ in self.slots for g in opt.param_groups}
        if len(rates) != 1:
            raise ValueError(f"one flat group needs one learning rate, got {sorted(rates)}")
        return rates.pop()

    def schedule(self, lr: float, count: int) -> torch.Tensor:
        """``(count, 2)``: -step size and sqrt(bias correction 2) of the next ``count`` Adam steps.

        Computed in double precision from the step number exactly as ``torch.optim.Adam`` does
        (lr / (1 - beta1^t) and (1 - beta2^t)^0.5), then used as float32 tensor operands, as
        Adam's Python scalars are.
        """
        beta1, beta2 = self.betas
        t = np.arange(self.step + 1, self.step + count + 1, dtype=np.float64)
        rows = np.stack([-(lr / (1 - beta1**t)), (1 - beta2**t) ** 0.5], 1)
        return torch.from_numpy(rows.astype(np.float32))


def adam_update_(
    theta: torch.Tensor, grad: torch.Tensor, exp_avg: torch.Tensor, exp_avg_sq: torch.Tensor,
    neg_step_size: torch.Tensor, bias_correction2_sqrt: torch.Tensor, betas: tuple[float, float],
    eps: float,
) -> None:
    """One Adam step on flat vectors, the operations of ``torch.optim.Adam`` (single-tensor form)."""
    beta1, beta2 = betas
    exp_avg.lerp_(grad, 1 - beta1)
    exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
    denom = (exp_avg_sq.sqrt() / bias_correction2_sqrt).add_(eps)
    theta.add_(neg_step_size * exp_avg / denom)


def clip_grad_norms(grads: Sequence[torch.Tensor], max_norm: float) -> list[torch.Tensor]:
    """``clip_grad_norm_`` for ``k`` stacked networks at once: one norm and one scale per network.

    Every gradient has the networks on its leading dimension; network j is scaled by
    min(1, max_norm / (||g_j|| + 1e-6)), as ``nn.utils.clip_grad_norm_`` scales one network.
    """
    k = grads[0].shape[0]
    norm = torch.stack([g.reshape(k, -1).square().sum(1) for g in grads]).sum(0).sqrt()
    coef = torch.clamp(max_norm / (norm + 1e-6), max=1.0)
    return [g * coef.view(k, *([1] * (g.dim() - 1))) for g in grads]


def critic_pair_update_(
    theta: torch.Tensor, exp_avg: torch.Tensor, exp_avg_sq: torch.Tensor, obs: torch.Tensor,
    targets: torch.Tensor, schedule: torch.Tensor, shapes: tuple, l2: float, max_norm: float,
    betas: tuple[float, float], eps: float,
) -> torch.Tensor:
    """:meth:`Agent.critic_step` on the flat critic pair: returns both losses, steps ``theta``.

    ``targets`` is ``(2, B)`` (reward then cost lambda-returns), ``schedule`` one row of
    :meth:`FlatAdam.schedule`. Loss_j = mean((V_j - target_j)^2) + l2 * sum of squared weights;
    its gradient by hand (:func:`stacked_mlp_backward`), each critic clipped on its own norm.
    """
    params = unflatten(theta, shapes)
    acts = stacked_mlp_forward(params, obs)
    err = acts[-1].squeeze(-1) - targets
    weights = params[0::2]
    losses = (err**2).mean(1) + l2 * torch.stack([(w**2).sum((1, 2)) for w in weights]).sum(0)
    grads = stacked_mlp_backward(params, acts, (2.0 / obs.shape[0]) * err.unsqueeze(-1))
    for j in range(0, len(grads), 2):
        grads[j] = grads[j] + (2.0 * l2) * params[j]
    grads = clip_grad_norms(grads, max_norm)
    grad = torch.cat([g.reshape(-1) for g in grads])
    adam_update_(theta, grad, exp_avg, exp_avg_sq, schedule[0], schedule[1], betas, eps)
    return losses


def critic_minibatch_update_(
    mb: torch.Tensor, schedule: torch.Tensor, theta: torch.Tensor, exp_avg: torch.Tensor,
    exp_avg_sq: torch.Tensor, shapes: tuple, l2: float, max_norm: float,
    betas: tuple[float, float], eps: float,
) -> torch.Tensor:
    """:func:`critic_pair_update_` on a packed minibatch: observation, reward and cost return."""
    return critic_pair_update_(theta, exp_avg, exp_avg_sq, mb[:, :-2], mb[:, -2:].t(), schedule,
                               shapes, l2, max_norm, betas, eps)


def critic_minibatch_updates_(mbs: torch.Tensor, schedules: torch.Tensor, *rest: Any) -> torch.Tensor:
    """:func:`critic_minibatch_update_` on ``k`` consecutive minibatches ``(k, B, F)``: ``(k, 2)``."""
    return torch.stack([critic_minibatch_update_(mbs[j], schedules[j], *rest)
                        for j in range(mbs.shape[0])])


UNROLL = 4
"""Minibatch steps per compiled call. A compiled call costs tens of microseconds of dispatch
before its kernels run, a quarter of a minibatch step; four steps in one graph (run in order, so
the same maths) pay it once. Eager runs take one step per call."""


def minibatch_groups(n: int, size: int, k: int) -> list[tuple[int, int, int]]:
    """The minibatches of a pass as ``(first row, count, rows)`` groups of up to ``k`` equal ones.

    The minibatches are rows ``[i * size, (i + 1) * size)`` in order, the last one ragged, as
    :meth:`Agent.minibatches` slices them.
    """
    full, groups, start = n // size, [], 0
    for count in [k] * (full // k) + [1] * (full % k):
        groups.append((start, count, size))
        start += count * size
    if n % size:
        groups.append((start, 1, n % size))
    return groups


def run_minibatches(steps: Callable[..., torch.Tensor], data: torch.Tensor, size: int,
                    schedule: torch.Tensor, k: int, *rest: Any) -> torch.Tensor:
    """One pass of ``steps`` (a ``..._updates_`` function) over the minibatches of ``data`` in
    order, ``k`` per call; returns the losses summed over the steps in double precision."""
    sums = torch.zeros(0, dtype=torch.float64)
    done = 0
    for start, count, rows in minibatch_groups(data.shape[0], size, k):
        block = data[start : start + count * rows].view(count, rows, data.shape[1])
        losses = steps(block, schedule[done : done + count], *rest).to(torch.float64).sum(0)
        sums = losses if done == 0 else sums + losses
        done += count
    return sums


COMPILE_OPTIONS = MappingProxyType({"cpp_wrapper": True, "compile_threads": 1})
"""Inductor settings: the C++ wrapper calls the kernels without Python's per-kernel overhead
(about 40% of a minibatch step's time otherwise); one compile thread keeps inductor from starting
a pool of compiler processes, each as big as this one, that would idle for the whole run."""


class CompiledStep:
    """``fn`` through ``torch.compile`` (inductor) when ``enabled``, else ``fn`` itself.

    Compilation happens on the first call for each input shape and is cached on disk, outside the
    project (inductor's default cache, ``/tmp/torchinductor_<user>``, or ``$TORCHINDUCTOR_CACHE_DIR``),
    so only the first run on a machine pays it in full (tens of seconds), later ones seconds. A compile
    that fails raises before the graph runs (``fullgraph=True``), so no input has been touched:
    the call then falls back to eager ``fn`` for good, with one warning. The compiled kernels
    compute the same maths as ``fn`` but may round differently (fused operations), so a run that
    fell back is not bit-identical to a compiled one.
    """

    def __init__(self, fn: Callable[..., Any], enabled: bool) -> None:
        self.fn = fn
        self.compiled: Callable[..., Any] | None = None
        if enabled:
            self.compiled = torch.compile(fn, fullgraph=True, dynamic=False,
                                          options=dict(COMPILE_OPTIONS))

    def __call__(self, *args: Any) -> Any:
        if self.compiled is not None:
            try:
                return self.compiled(*args)
            except Exception as exc:  # noqa: BLE001 - any compiler failure means: run eager
                warnings.warn(f"torch.compile of {self.fn.__name__} failed ({type(exc).__name__}: "
                              f"{exc}); falling back to eager PyTorch", RuntimeWarning, stacklevel=2)
                self.compiled = None
        return self.fn(*args)


class CriticPair:
    """Both critics as one :class:`StackedMLP` (k = 2) with their Adam state, for the fast path.

    An update runs :meth:`begin`, then shuffled passes of minibatch steps (:meth:`run_pass`,
    whose losses :meth:`pass_sums` returns in order), then :meth:`end`. With
    ``TrainConfig.processes >= 2`` the passes run in a second process (:class:`CriticProcess`)
    while this one goes on with the actor's steps; PPO's one-process path instead fuses each
    critic step into its minibatch step (:func:`safecl.agents.ppo.ppo_minibatch_update_`).
    """

    def __init__(self, model: ActorCritic, optimizers: Sequence[torch.optim.Optimizer],
                 cfg: TrainConfig, minibatch_size: int) -> None:
        nets = [model.reward_critic.net, model.cost_critic.net]
        obs_dim = nets[0][0].in_features
        self.net = StackedMLP([obs_dim, *cfg.hidden_sizes, 1], k=2)
        slots = [(optimizers[net], p, index, net) for p, index, net in self.net.slots(nets)]
        self.adam = FlatAdam(self.net.layout, slots)
        self.settings = (self.net.layout.shapes, cfg.critic_l2, cfg.max_grad_norm,
                         self.adam.betas, self.adam.eps)
        """The constant arguments of :func:`critic_minibatch_update_` after the state."""
        self.compiled = cfg.compute_backend == "compiled"
        self.unroll = UNROLL if self.compiled else 1
        self.steps = CompiledStep(critic_minibatch_updates_, self.compiled)
        self.remote = cfg.processes is not None and cfg.processes >= 2
        self._process = None
        if self.remote:
            shapes = [(count, rows, obs_dim + 2) for _, count, rows in
                      minibatch_groups(cfg.steps_per_epoch, minibatch_size, self.unroll)]
            self._process = CriticProcess(self.settings, self.compiled, self.unroll, shapes)
            """Started now: it boots and compiles while the first epoch collects, apart from
            this process's compilation at the first update (two at once would double the
            compilers' memory)."""
        self._data = torch.zeros(0)
        self._results: list[torch.Tensor | None] = []
        self._steps = 0

    def begin(self, batch: RolloutBatch) -> None:
        """Load parameters and moments from the modules and optimisers, and the epoch's data."""
        self.adam.load()
        self._data = torch.cat([batch.obs, batch.ret_r[:, None], batch.ret_c[:, None]], 1)
        self._results, self._steps = [], 0
        if self._process is not None:
            self._process.begin(self.adam, self._data)

    def run_pass(self, perm: torch.Tensor, minibatch_size: int, schedule: torch.Tensor) -> None:
        """One pass over the data in the order ``perm``, ``schedule`` holding its Adam scalars."""
        self.run_passes([(perm, schedule)], minibatch_size)

    def run_passes(self, passes: Sequence[tuple[torch.Tensor, torch.Tensor]],
                   minibatch_size: int) -> None:
        """Passes ``(perm, schedule)`` one after the other, as many :meth:`run_pass` calls.

        In the other process they travel as one message: with one message per pass, this
        process would block in the pipe's write as soon as the messages outgrew the pipe's
        buffer, until the other process had worked through all but the last pass.
        """
        n = self._data.shape[0]
        self._steps += len(passes) * -(-n // minibatch_size)
        if self._process is not None:
            self._process.run_passes(passes, minibatch_size)
            self._results += [None] * len(passes)
            return
        state = (self.adam.theta, self.adam.exp_avg, self.adam.exp_avg_sq)
        for perm, schedule in passes:
            self._results.append(run_minibatches(self.steps, self._data[perm], minibatch_size,
                                                 schedule, self.unroll, *state, *self.settings))

    def pass_sums(self) -> torch.Tensor:
        """Both losses summed over the steps of the oldest pass not yet collected (float64)."""
        sums = self._results.pop(0)
        return self._process.pass_sums() if sums is None else sums

    def end(self, fused_steps: int = 0) -> None:
        """Store parameters, moments and step count back into the modules and optimisers.

        ``fused_steps`` counts the steps taken outside :meth:`run_pass` (PPO's fused ones).
        """
        if self._process is not None:
            self._process.end(self.adam)
        self.adam.step += self._steps + fused_steps
        self.adam.store()

    def start_passes(self, batch: RolloutBatch, generator: torch.Generator, minibatch_size: int,
                     passes: int) -> Callable[[], tuple[list[float], int]]:
        """Start ``passes`` shuffled passes of both critics (CPO's critics) at once.

        The permutations are drawn now, in the plain loop's order. The returned function waits
        for the passes (in the other process they run meanwhile), ends the update and gives the
        sums of both losses over all steps and the number of steps, as the plain loop
        accumulates them.
        """
        self.begin(batch)
        per_pass = -(-len(batch) // minibatch_size)
        schedule = self.adam.schedule(self.adam.lr(), passes * per_pass)
        self.run_passes([(torch.randperm(len(batch), generator=generator),
                          schedule[p * per_pass : (p + 1) * per_pass]) for p in range(passes)],
                        minibatch_size)

        def finish() -> tuple[list[float], int]:
            sums = sum((self.pass_sums() for _ in range(passes)), torch.zeros(2, dtype=torch.float64))
            self.end()
            return sums.tolist(), passes * per_pass

        return finish

    def close(self) -> None:
        if self._process is not None:
            self._process.close()
            self._process = None


def _critic_process_main(conn: Any, settings: tuple, compiled: bool, unroll: int,
                         warmup_shapes: Sequence[tuple[int, int, int]]) -> None:
    """The loop of :class:`CriticProcess`'s process: begin, passes, end, until close.

    Compiled, it first runs each minibatch-block shape of a pass once on scratch tensors, so that
    the compilation is done before the first update needs it.
    """
    helper_process_setup()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)  # this process only updates critics: see subnormals_flushed
    steps = CompiledStep(critic_minibatch_updates_, compiled)
    state: list[torch.Tensor] = []
    data = torch.zeros(0)
    with torch.no_grad():
        if compiled:
            size = sum(math.prod(shape) for shape in settings[0])
            for shape in dict.fromkeys(warmup_shapes):
                scratch = [torch.zeros(size) for _ in range(3)]
                steps(torch.zeros(shape), torch.ones(shape[0], 2), *scratch, *settings)
        while True:
            message = conn.recv()
            try:
                if message[0] == "begin":
                    state = [torch.from_numpy(a) for a in message[1]]
                    data = torch.from_numpy(message[2])
                elif message[0] == "passes":
                    minibatch_size, passes = message[1:]
                    for perm, schedule in passes:
                        sums = run_minibatches(steps, data[torch.from_numpy(perm)], minibatch_size,
                                               torch.from_numpy(schedule), unroll, *state, *settings)
                        conn.send(("ok", sums.numpy()))
                elif message[0] == "end":
                    conn.send(("ok", [t.numpy() for t in state]))
                else:
                    return
            except Exception:  # noqa: BLE001 - reported to the parent, which raises
                conn.send(("error", traceback.format_exc()))


class CriticProcess:
    """A second process that runs the critics' minibatch steps while this one runs the actor's.

    Actor and critics share the minibatches but nothing else: each step of one needs only the
    other's data order, so a pass of the critics can run on a second core during the same pass of
    the actor, and the KL early stop, decided after the pass, applies to both alike. The process
    gets the epoch's observations and returns, the critics' flat parameters and moments and, per
    pass, the permutation and Adam scalars (small numpy messages: no shared state), and sends back
    each pass's loss sums and, at the end, the new parameters and moments. It runs the same
    function as the one-process path, so the results are the same.
    """

    def __init__(self, settings: tuple, compiled: bool, unroll: int,
                 warmup_shapes: Sequence[tuple[int, int, int]]) -> None:
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_critic_process_main,
                                 args=(child, settings, compiled, unroll, list(warmup_shapes)),
                                 name="safecl-critics", daemon=True)
        self._proc.start()
        child.close()
        self._finalizer = weakref.finalize(self, _stop_process, self._conn, self._proc)

    def _reply(self) -> Any:
        try:
            status, value = self._conn.recv()
        except EOFError as exc:
            raise RuntimeError(
                "the critics' process died (it is spawned: a script that trains must guard its "
                "entry point with `if __name__ == '__main__':`)") from exc
        if status == "error":
            raise RuntimeError(f"the critics' process failed:\n{value}")
        return value

    def begin(self, adam: FlatAdam, data: torch.Tensor) -> None:
        state = [adam.theta.numpy(), adam.exp_avg.numpy(), adam.exp_avg_sq.numpy()]
        self._conn.send(("begin", state, data.numpy()))

    def run_passes(self, passes: Sequence[tuple[torch.Tensor, torch.Tensor]],
                   minibatch_size: int) -> None:
        """Send passes ``(perm, schedule)`` in one message; each pass's sums come back alone."""
        self._conn.send(("passes", minibatch_size,
                         [(perm.numpy(), schedule.contiguous().numpy()) for perm, schedule in passes]))

    def pass_sums(self) -> torch.Tensor:
        return torch.from_numpy(self._reply())

    def end(self, adam: FlatAdam) -> None:
        self._conn.send(("end",))
        for flat, value in zip((adam.theta, adam.exp_avg, adam.exp_avg_sq), self._reply()):
            flat.copy_(torch.from_numpy(value))

    def close(self) -> None:
        self._finalizer()


def _stop_process(conn: Any, proc: Any) -> None:
    try:
        conn.send(("close",))
    except (OSError, ValueError):
        pass
    join_or_terminate(proc)
    conn.close()
