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

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch import nn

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
    """MSE to the lambda-return plus ``l2`` times the sum of squared weights (SPEC 3)."""
    return ((critic(obs) - target) ** 2).mean() + l2 * critic.l2()


def clip_and_step(module: nn.Module, optimizer: torch.optim.Optimizer, max_norm: float) -> None:
    nn.utils.clip_grad_norm_(module.parameters(), max_norm)
    optimizer.step()


class Agent:
    """Base of all agents: holds the networks, an optional EWC component and the critics' Adam."""

    def __init__(
        self, cfg: TrainConfig, obs_dim: int, act_dim: int, ewc: EWC | None = None,
        critic_lr: float | None = None,
    ) -> None:
        self.cfg = cfg
        torch.manual_seed(cfg.seed)
        self.model = ActorCritic(obs_dim, act_dim, cfg.hidden_sizes)
        self.ewc = ewc
        lr = cfg.critic_lr if critic_lr is None else critic_lr
        self.reward_critic_opt = torch.optim.Adam(self.model.reward_critic.parameters(), lr=lr)
        self.cost_critic_opt = torch.optim.Adam(self.model.cost_critic.parameters(), lr=lr)
        self.generator = torch.Generator().manual_seed(cfg.seed + 1)
        """Draws minibatch permutations; its state is checkpointed."""
        self.critic_pair = (
            CriticPair(self.model, (self.reward_critic_opt, self.cost_critic_opt), cfg)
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


def inductor_cache_dir() -> Path:
    """Where compiled kernels are cached across runs: ``$TORCHINDUCTOR_CACHE_DIR`` if set, else
    ``~/.cache/safecl/torchinductor`` (outside the project, so run folders stay clean)."""
    default = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "safecl" / "torchinductor"
    return Path(os.environ.get("TORCHINDUCTOR_CACHE_DIR", default))


class CompiledStep:
    """``fn`` through ``torch.compile`` (inductor) when ``enabled``, else ``fn`` itself.

    Compilation happens on the first call for each input shape and is cached on disk
    (:func:`inductor_cache_dir`), so only the first run on a machine pays it in full. A compile
    that fails raises before the graph runs (``fullgraph=True``), so no input has been touched:
    the call then falls back to eager ``fn`` for good, with one warning. The compiled kernels
    compute the same maths as ``fn`` but may round differently (fused operations), so a run that
    fell back is not bit-identical to a compiled one.
    """

    def __init__(self, fn: Callable[..., Any], enabled: bool) -> None:
        self.fn = fn
        self.compiled: Callable[..., Any] | None = None
        if enabled:
            os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(inductor_cache_dir()))
            self.compiled = torch.compile(fn, fullgraph=True, dynamic=False)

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
    """Both critics as one :class:`StackedMLP` (k = 2) with their Adam state, for the fast path."""

    def __init__(self, model: ActorCritic, optimizers: Sequence[torch.optim.Optimizer],
                 cfg: TrainConfig) -> None:
        nets = [model.reward_critic.net, model.cost_critic.net]
        obs_dim = nets[0][0].in_features
        self.net = StackedMLP([obs_dim, *cfg.hidden_sizes, 1], k=2)
        slots = [(optimizers[net], p, index, net) for p, index, net in self.net.slots(nets)]
        self.adam = FlatAdam(self.net.layout, slots)
        self.cfg = cfg
        self.update = CompiledStep(critic_pair_update_, cfg.compute_backend == "compiled")

    def train(self, batch: RolloutBatch, generator: torch.Generator, minibatch_size: int,
              passes: int) -> tuple[float, float, int]:
        """``passes`` shuffled passes of minibatch steps of both critics (what CPO's critics do).

        Returns the sums of both losses over all steps and the number of steps, as the plain loop
        accumulates them. The minibatches are the plain loop's: the same ``randperm`` draws.
        """
        cfg, n = self.cfg, len(batch)
        packed = torch.cat([batch.obs, batch.ret_r[:, None], batch.ret_c[:, None]], 1)
        d = batch.obs.shape[1]
        per_pass = -(-n // minibatch_size)
        self.adam.load()
        schedule = self.adam.schedule(self.adam.lr(), passes * per_pass)
        sums = torch.zeros(2, dtype=torch.float64)
        steps = 0
        for _ in range(passes):
            data = packed[torch.randperm(n, generator=generator)]
            for start in range(0, n, minibatch_size):
                mb = data[start : start + minibatch_size]
                sums += self.update(
                    self.adam.theta, self.adam.exp_avg, self.adam.exp_avg_sq, mb[:, :d],
                    mb[:, d:].t(), schedule[steps], self.net.layout.shapes, cfg.critic_l2,
                    cfg.max_grad_norm, self.adam.betas, self.adam.eps)
                steps += 1
        self.adam.step += steps
        self.adam.store()
        return float(sums[0]), float(sums[1]), steps
