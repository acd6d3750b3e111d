"""Minibatch steps on flat vectors: Adam, gradient clipping, and the compiled calls that run them.

A fast update keeps each optimiser's parameters and moments as flat vectors (:class:`FlatAdam`),
steps them with the operations of ``torch.optim.Adam`` (:func:`adam_update_`) after
``clip_grad_norm_``'s scaling (:func:`clip_grad_norms`), and runs a pass of minibatch steps
through one function (:func:`run_minibatches`), optionally compiled (:class:`CompiledStep`,
``compute_backend="compiled"``).
"""

from __future__ import annotations

import warnings
from types import MappingProxyType
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np
import torch
from torch import nn

from safecl.fast.networks import FlatLayout


class AdamState(NamedTuple):
    """A flat group's Adam state: parameters, first and second moments, one flat vector each.

    The minibatch steps update all three in place. The same structure holds a batch of seeds'
    states, each field then ``(S, P)`` (:mod:`safecl.fast.seeds`).
    """

    theta: torch.Tensor
    exp_avg: torch.Tensor
    exp_avg_sq: torch.Tensor


class AdamSettings(NamedTuple):
    """An Adam group's constants: (beta1, beta2) and eps (Python numbers, constants of a compiled
    graph)."""

    betas: tuple[float, float]
    eps: float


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
            raise ValueError("the fast backend supports plain Adam with one (betas, eps) per group only")
        (betas, eps), = settings
        self.settings = AdamSettings(betas, eps)

    @property
    def state(self) -> AdamState:
        """The flat vectors the minibatch steps update in place."""
        return AdamState(self.theta, self.exp_avg, self.exp_avg_sq)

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
        beta1, beta2 = self.settings.betas
        t = np.arange(self.step + 1, self.step + count + 1, dtype=np.float64)
        rows = np.stack([-(lr / (1 - beta1**t)), (1 - beta2**t) ** 0.5], 1)
        return torch.from_numpy(rows.astype(np.float32))


def adam_update_(
    state: AdamState, grad: torch.Tensor, neg_step_size: torch.Tensor,
    bias_correction2_sqrt: torch.Tensor, settings: AdamSettings,
) -> None:
    """One Adam step of ``state`` in place, the operations of ``torch.optim.Adam`` (single-tensor form).

    m <- beta1 m + (1 - beta1) g,  v <- beta2 v + (1 - beta2) g^2,
    theta <- theta - (lr / (1 - beta1^t)) m / (sqrt(v) / sqrt(1 - beta2^t) + eps),
    the step's two scalars from :meth:`FlatAdam.schedule`.
    """
    beta1, beta2 = settings.betas
    state.exp_avg.lerp_(grad, 1 - beta1)
    state.exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
    denom = (state.exp_avg_sq.sqrt() / bias_correction2_sqrt).add_(settings.eps)
    state.theta.add_(neg_step_size * state.exp_avg / denom)


def clip_grad_norms(grads: Sequence[torch.Tensor], max_norm: float) -> list[torch.Tensor]:
    """``clip_grad_norm_`` for ``k`` stacked networks at once: one norm and one scale per network.

    Every gradient has the networks on its leading dimension; network j is scaled by
    min(1, max_norm / (||g_j|| + 1e-6)), as ``nn.utils.clip_grad_norm_`` scales one network.
    """
    k = grads[0].shape[0]
    norm = torch.stack([g.reshape(k, -1).square().sum(1) for g in grads]).sum(0).sqrt()
    coef = torch.clamp(max_norm / (norm + 1e-6), max=1.0)
    return [g * coef.view(k, *([1] * (g.dim() - 1))) for g in grads]


UNROLL = 4
"""Minibatch steps per compiled call. A compiled call pays a fixed dispatch cost before its
kernels run, which is not small beside one minibatch step; four steps in one graph (run in
order, so the same maths) pay it once. Eager runs take one step per call."""


def minibatch_groups(n: int, size: int, k: int) -> list[tuple[int, int, int]]:
    """The minibatches of a pass as ``(first row, count, rows)`` groups of up to ``k`` equal ones.

    The minibatches are rows ``[i * size, (i + 1) * size)`` in order, the last one ragged, as
    :meth:`safecl.agents.base.Agent.minibatches` slices them.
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
"""Inductor settings: the C++ wrapper calls the kernels without Python's per-kernel overhead;
one compile thread keeps inductor from starting a pool of compiler processes, each as big as
this one, that would idle for the whole run."""


RECOMPILE_LIMIT = 64
"""Compiled graphs kept per function in one process (torch's default is 8). A graph is compiled
for each input shape and each set of constants (clip ratio, max grad norm, EWC strengths), and
dynamo's cache is per function, shared by every agent of the process: a process that builds
several compiled agents one after another (``safecl bench`` over robots and algorithms, the test
suite) would otherwise exhaust it and, with ``fullgraph=True``, fall back to eager for the rest.
A training run needs a few (one per minibatch shape)."""


class CompiledStep:
    """``fn`` through ``torch.compile`` (inductor) when ``enabled``, else ``fn`` itself.

    Compilation happens on the first call for each input shape and is cached on disk, outside the
    project (inductor's default cache, ``/tmp/torchinductor_<user>``, or ``$TORCHINDUCTOR_CACHE_DIR``),
    so only the first run on a machine pays it in full. A compile
    that fails raises before the graph runs (``fullgraph=True``), so no input has been touched:
    the call then falls back to eager ``fn`` for good, with one warning. The compiled kernels
    compute the same maths as ``fn`` but may round differently (fused operations), so a run that
    fell back is not bit-identical to a compiled one.
    """

    def __init__(self, fn: Callable[..., Any], enabled: bool) -> None:
        self.fn = fn
        self.compiled: Callable[..., Any] | None = None
        if enabled:
            import torch._dynamo.config as dynamo_config

            dynamo_config.recompile_limit = max(dynamo_config.recompile_limit, RECOMPILE_LIMIT)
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
