"""The networks as the fast backend computes them: flat parameter vectors, the backward by hand.

The plain modules (:mod:`safecl.agents.networks`) are the reference; this computes the same maths
on flat float32 vectors. A minibatch step of PPO is then about thirty tensor operations (a few
matrix products, fused elementwise work, Adam on one vector per optimiser) instead of the
hundreds of small operations, autograd nodes and per-parameter optimiser loops of the modules,
which at minibatch 64 cost more than the arithmetic itself.

- :class:`StackedMLP` lays ``k`` MLPs of one shape side by side (the two critics: k = 2), with
  their forward (:func:`stacked_mlp_forward`), the chain rule written out
  (:func:`stacked_mlp_backward`) and the forward-mode derivative (:func:`stacked_mlp_jvp`);
- :class:`FusedActorCritic` is the acting policy of the fast agents (the collector's and the
  evaluation's, see :class:`safecl.agents.networks.ActingPolicy`): actor mean and both critics in
  one numpy forward.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from torch import nn

from safecl.agents.networks import ActingStep, ActorCritic, linear_layers


class FlatLayout:
    """Where each tensor of a group lives in one flat vector: shapes laid end to end."""

    def __init__(self, shapes: Sequence[tuple[int, ...]]) -> None:
        self.shapes = tuple(tuple(s) for s in shapes)
        self.size = sum(math.prod(s) for s in self.shapes)

    def views(self, flat: torch.Tensor) -> list[torch.Tensor]:
        """Views of ``flat`` shaped like the group's tensors (writing to one writes ``flat``)."""
        return unflatten(flat, self.shapes)


def unflatten(flat: torch.Tensor, shapes: Sequence[tuple[int, ...]]) -> list[torch.Tensor]:
    """Views of ``flat`` with the given shapes, laid end to end (as :class:`FlatLayout` lays them)."""
    views, offset = [], 0
    for shape in shapes:
        n = math.prod(shape)
        views.append(flat[offset : offset + n].view(shape))
        offset += n
    return views


def per_network(x: torch.Tensor, k: int) -> torch.Tensor:
    """``x`` as ``(k, B, in)``: a shared input ``(B, in)`` expanded (no copy), a per-network one as it is."""
    return x if x.dim() == 3 else x.expand(k, *x.shape)


def stacked_mlp_forward(params: Sequence[torch.Tensor], x: torch.Tensor) -> list[torch.Tensor]:
    """Forward of ``k`` stacked tanh MLPs (see :class:`StackedMLP`) on the input ``x``.

    ``params`` alternate weight blocks ``(k, out, in)`` and bias blocks ``(k, out)``; ``x`` is
    either one input ``(B, in)`` shared by the ``k`` networks (the two critics of one agent) or
    one per network, ``(k, B, in)`` (the actors of ``k`` seeds, :mod:`safecl.fast.seeds`).
    Returns the input of every layer and the output: ``[x, h_1 (k, B, .), ..., out (k, B, .)]``.
    """
    acts = [x]
    depth = len(params) // 2
    h = per_network(x, params[0].shape[0])
    for layer in range(depth):
        weight, bias = params[2 * layer], params[2 * layer + 1]
        h = torch.baddbmm(bias.unsqueeze(1), h, weight.transpose(1, 2))
        if layer < depth - 1:
            h = torch.tanh(h)
        acts.append(h)
    return acts


def tanh_derivatives(acts: Sequence[torch.Tensor]) -> list[torch.Tensor]:
    """1 - h_l^2 of every hidden layer of :func:`stacked_mlp_forward`'s activations, in order.

    The derivatives the backward and forward-mode passes multiply by; a caller that runs many
    passes on the same activations (the conjugate gradient's Fisher-vector products) computes
    them once and passes them as ``derivs``.
    """
    return [1 - h * h for h in acts[1:-1]]


def stacked_mlp_backward(
    params: Sequence[torch.Tensor], acts: Sequence[torch.Tensor], d_out: torch.Tensor,
    per_sample_squares: bool = False, derivs: Sequence[torch.Tensor] | None = None,
    sample_weights: torch.Tensor | None = None,
) -> list[torch.Tensor]:
    """Gradients of sum_n d_out_n . out_n for every parameter of :func:`stacked_mlp_forward`.

    ``d_out`` has the output's shape ``(k, B, out)``; the result follows ``params``' order. With
    ``per_sample_squares`` each entry is instead the sum over the B samples of the squared
    per-sample gradient (the diagonal empirical Fisher times B when ``d_out`` holds the per-sample
    gradients of log-likelihoods), each square times its sample's weight where
    ``sample_weights`` (shape ``(B,)``) is given. ``derivs``: :func:`tanh_derivatives` of
    ``acts``, if at hand.
    """
    depth = len(params) // 2
    grads: list[torch.Tensor] = []
    dz = d_out
    for layer in range(depth - 1, -1, -1):
        inp = acts[layer] if layer > 0 else per_network(acts[0], dz.shape[0])
        if per_sample_squares:
            sq = dz * dz
            if sample_weights is not None:
                sq = sq * sample_weights.unsqueeze(-1)
            grads += [(sq.sum(1)), sq.transpose(1, 2) @ (inp * inp)]
        else:
            grads += [dz.sum(1), dz.transpose(1, 2) @ inp]
        if layer > 0:
            deriv = derivs[layer - 1] if derivs is not None else 1 - inp * inp
            dz = (dz @ params[2 * layer]) * deriv
    return grads[::-1]


def stacked_mlp_jvp(
    params: Sequence[torch.Tensor], acts: Sequence[torch.Tensor], tangents: Sequence[torch.Tensor],
    derivs: Sequence[torch.Tensor] | None = None,
) -> torch.Tensor:
    """Forward-mode derivative of :func:`stacked_mlp_forward`'s output along ``tangents``.

    ``tangents`` is a direction in parameter space, shaped like ``params``; ``acts`` are the
    forward's activations. With dh_0 = 0: dz_l = dh_{l-1} W_l^T + h_{l-1} dW_l^T + db_l and
    dh_l = (1 - h_l^2) dz_l. Returns d out, ``(k, B, out)``. ``derivs``: :func:`tanh_derivatives`
    of ``acts``, if at hand.
    """
    depth = len(params) // 2
    d_h: torch.Tensor | None = None
    for layer in range(depth):
        weight, d_weight, d_bias = params[2 * layer], tangents[2 * layer], tangents[2 * layer + 1]
        inp = acts[layer] if layer > 0 else per_network(acts[0], weight.shape[0])
        dz = torch.baddbmm(d_bias.unsqueeze(1), inp, d_weight.transpose(1, 2))
        if d_h is not None:
            dz = torch.baddbmm(dz, d_h, weight.transpose(1, 2))
        if layer == depth - 1:
            return dz
        d_h = dz * (derivs[layer] if derivs is not None else 1 - acts[layer + 1] ** 2)
    raise ValueError("an MLP needs at least one layer")


class StackedMLP:
    """``k`` tanh MLPs of identical sizes as one set of batched tensors, with a hand-written backward.

    Layer ``l`` of all ``k`` networks is one weight block ``(k, out, in)`` and one bias block
    ``(k, out)`` of a flat vector (:attr:`layout`), so the two critics (``k = 2``) cost one batched
    matrix product per layer, and a minibatch's gradients come from the chain rule written out
    (:func:`stacked_mlp_backward`) instead of autograd:

        z_l = h_{l-1} W_l^T + b_l,   h_l = tanh(z_l) (not on the last layer),
        dW_l = dz_l^T h_{l-1},   db_l = sum_n dz_l,   dz_{l-1} = (dz_l W_l) * (1 - h_{l-1}^2).

    The same recursion with squared factors gives the EWC Fisher: a linear layer's per-sample
    weight gradient is the outer product dz_n h_n^T, so the sum over samples of its square is
    (dz^2)^T (h^2), one matrix product instead of one gradient per sample.
    """

    def __init__(self, sizes: Sequence[int], k: int) -> None:
        self.sizes = tuple(sizes)
        self.k = k
        shapes: list[tuple[int, ...]] = []
        for fan_in, fan_out in zip(self.sizes[:-1], self.sizes[1:]):
            shapes += [(k, fan_out, fan_in), (k, fan_out)]
        self.layout = FlatLayout(shapes)

    def slots(self, nets: Sequence[nn.Sequential]) -> list[tuple[nn.Parameter, int, int]]:
        """``(parameter, tensor index in the layout, network index)`` for the parameters of ``nets``."""
        out = []
        for net_index, net in enumerate(nets):
            for layer, linear in enumerate(linear_layers(net)):
                out += [(linear.weight, 2 * layer, net_index), (linear.bias, 2 * layer + 1, net_index)]
        return out


def stacked_tanh_forward(x: np.ndarray, weights: Sequence[np.ndarray], biases: Sequence[np.ndarray]) -> np.ndarray:
    """The numpy forward of stacked tanh MLPs: per layer ``x @ W + b`` (numpy broadcasting the
    stack axes: each matrix of the stack multiplied apart), tanh between layers, linear out."""
    h = x
    last = len(weights) - 1
    for depth, (weight, bias) in enumerate(zip(weights, biases)):
        h = np.matmul(h, weight)
        h += bias
        if depth < last:
            np.tanh(h, out=h)
    return h


class FusedActorCritic:
    """Actor mean and both critics in one forward: one stacked matrix product per layer.

    A numpy snapshot of ``model`` for collecting and evaluating (rebuild it after the networks
    change). Layer l of the three networks is one ``(3, in, out)`` stack, so a batch of
    observations goes through all three at once; the last layers are padded with zero columns to
    the action size, which adds outputs nobody reads and leaves the real ones untouched. It runs
    in numpy: at a batch of 10 to 20 rows the per-operation overhead of PyTorch, not the
    arithmetic, would set the cost.

    It is the fast agents' acting policy, :class:`~safecl.agents.networks.ActingPolicy`'s
    interface (:meth:`step`, :meth:`values`, :meth:`mean_action`) over :meth:`forward` and
    :meth:`sample`: a step's observations and the previous step's true next states
    (``bootstrap``) go through the networks as one batch.
    """

    def __init__(self, model: ActorCritic) -> None:
        nets = [model.actor.mean, model.reward_critic.net, model.cost_critic.net]
        self.act_dim = model.actor.log_std.shape[0]
        self.weights: list[np.ndarray] = []
        self.biases: list[np.ndarray] = []
        with torch.no_grad():
            for row in zip(*(linear_layers(net) for net in nets)):
                width = max(linear.out_features for linear in row)
                weight = np.zeros((3, row[0].in_features, width), np.float32)
                bias = np.zeros((3, 1, width), np.float32)
                for k, linear in enumerate(row):
                    weight[k, :, : linear.out_features] = linear.weight.detach().t().numpy()
                    bias[k, 0, : linear.out_features] = linear.bias.detach().numpy()
                self.weights.append(weight)
                self.biases.append(bias)
            self.std = model.actor.log_std.detach().exp().numpy()

    def forward(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(action mean, V_r, V_c) of a float32 batch of normalised observations."""
        h = stacked_tanh_forward(obs, self.weights, self.biases)
        return h[0, :, : self.act_dim], h[1, :, 0], h[2, :, 0]

    def sample(self, mean: np.ndarray, generator: torch.Generator | None) -> tuple[np.ndarray, np.ndarray]:
        """Actions and their log-probabilities, drawn as :meth:`ActorCritic.step` draws them.

        The noise comes from ``generator`` with the same ``torch.randn`` call, so a run's
        random stream is the plain agent's.
        """
        noise = torch.randn(mean.shape, generator=generator, dtype=torch.float32).numpy()
        act = mean + self.std * noise
        return act, gaussian_log_prob(act, mean, self.std)

    def step(self, obs: np.ndarray, generator: torch.Generator | None,
             bootstrap: np.ndarray | None = None) -> ActingStep:
        """:meth:`ActingPolicy.step <safecl.agents.networks.ActingPolicy.step>` in one forward
        of ``obs`` and ``bootstrap`` stacked."""
        n = obs.shape[0]
        rows = obs if bootstrap is None else np.concatenate([obs, bootstrap])
        mean, v_r, v_c = self.forward(rows)
        act, logp = self.sample(mean[:n], generator)
        next_values = None if bootstrap is None else (v_r[n:], v_c[n:])
        return ActingStep(act, logp, v_r[:n], v_c[:n], next_values)

    def values(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(V_r, V_c) of a float32 batch of normalised observations."""
        _, v_r, v_c = self.forward(obs)
        return v_r, v_c

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action: the Gaussian's mean."""
        return self.forward(obs)[0]


class FusedSeeds:
    """S seeds' :class:`FusedActorCritic` snapshots as one forward: layer l of their 3S networks
    one ``(S, 3, in, out)`` stack.

    A batch of seeds (:mod:`safecl.training.seed_batch`) acts for all its seeds at each step in
    one forward instead of S. Each seed's rows go through its own three networks only, by the
    same matrix products (numpy multiplies each of the stack's matrices apart, as it does the
    single snapshot's three), and each seed samples from its own generator (:meth:`FusedActorCritic.sample`),
    so every seed's step is the one its own snapshot takes.
    """

    def __init__(self, policies: Sequence[FusedActorCritic]) -> None:
        self.policies = list(policies)
        self.act_dim = self.policies[0].act_dim
        layers = range(len(self.policies[0].weights))
        self.weights = [np.stack([p.weights[layer] for p in self.policies]) for layer in layers]
        self.biases = [np.stack([p.biases[layer] for p in self.policies]) for layer in layers]

    def forward(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(action means ``(S, R, A)``, V_r ``(S, R)``, V_c ``(S, R)``) of each seed's float32 rows ``(S, R, obs)``."""
        h = stacked_tanh_forward(rows[:, None], self.weights, self.biases)
        return h[:, 0, :, : self.act_dim], h[:, 1, :, 0], h[:, 2, :, 0]

    def step(self, obs: Sequence[np.ndarray], generators: Sequence[torch.Generator],
             bootstraps: Sequence[np.ndarray | None]) -> list[ActingStep]:
        """Every seed's :meth:`FusedActorCritic.step` on its observations and bootstrap rows
        (all seeds' of one shape, or all None), in one forward."""
        n = obs[0].shape[0]
        rows = np.stack([o if b is None else np.concatenate([o, b]) for o, b in zip(obs, bootstraps)])
        mean, v_r, v_c = self.forward(rows)
        steps = []
        for s, (policy, generator, bootstrap) in enumerate(zip(self.policies, generators, bootstraps)):
            act, logp = policy.sample(mean[s, :n], generator)
            next_values = None if bootstrap is None else (v_r[s, n:], v_c[s, n:])
            steps.append(ActingStep(act, logp, v_r[s, :n], v_c[s, :n], next_values))
        return steps


def gaussian_log_prob(act: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """log N(act; mean, std^2) summed over action dimensions, term for term as ``Normal.log_prob``."""
    var = std**2
    log_norm = np.float32(math.log(math.sqrt(2 * math.pi)))
    return (-((act - mean) ** 2) / (2 * var) - np.log(std) - log_norm).sum(-1)
