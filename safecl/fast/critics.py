"""Both critics as one flat pair, their minibatch steps, and the second process that can run them.

The critics' update is the plain one (:meth:`safecl.agents.base.Agent.critic_step`: MSE to the
lambda-return plus L2 on the weights, both gradients clipped on their own norms, Adam) on the two
networks stacked (:class:`~safecl.fast.networks.StackedMLP`, k = 2). Actor and critics share
only the minibatch order, so with ``TrainConfig.processes >= 2`` the critics' passes run in a
second process (:class:`CriticProcess`) while this one takes the actor's steps.
"""

from __future__ import annotations

import math
import multiprocessing
import traceback
import weakref
from typing import Any, Callable, NamedTuple, Sequence

import torch

from safecl._processes import helper_process_setup, join_or_terminate
from safecl.agents.buffer import RolloutBatch
from safecl.agents.networks import ActorCritic
from safecl.config import TrainConfig
from safecl.fast.networks import StackedMLP, stacked_mlp_backward, stacked_mlp_forward, unflatten
from safecl.fast.steps import (
    UNROLL,
    AdamSettings,
    AdamState,
    CompiledStep,
    FlatAdam,
    adam_update_,
    clip_grad_norms,
    minibatch_groups,
    run_minibatches,
)


class CriticSettings(NamedTuple):
    """The constants of a critic pair's minibatch step (Python numbers and shapes: constants of a
    compiled graph)."""

    shapes: tuple
    """The pair's :class:`~safecl.fast.networks.StackedMLP` layout (k = 2)."""
    l2: float
    """``TrainConfig.critic_l2``: the weight of the squared weights in each critic's loss."""
    max_grad_norm: float
    """Each critic's gradient is clipped to this norm on its own."""
    adam: AdamSettings


def stacked_critic_gradients(
    params: list[torch.Tensor], obs: torch.Tensor, targets: torch.Tensor, l2: float,
) -> tuple[list[torch.Tensor], torch.Tensor]:
    """``k`` stacked critics' losses and gradients on a minibatch, not yet clipped: (gradients, losses).

    ``params`` are the critics' layer blocks (:func:`stacked_mlp_forward`), ``targets`` is
    ``(k, B)``, ``obs`` shared ``(B, in)`` or one per critic ``(k, B, in)``. Loss_j =
    mean((V_j - target_j)^2) + l2 * sum of squared weights; its gradient by hand
    (:func:`stacked_mlp_backward`): 2 (V_j - target_j) / B at the output, plus 2 l2 W on each
    weight. One tensor per layer, the critics on its leading dimension; losses ``(k,)``.
    """
    acts = stacked_mlp_forward(params, obs)
    err = acts[-1].squeeze(-1) - targets
    weights = params[0::2]
    losses = (err**2).mean(1) + l2 * torch.stack([(w**2).sum((1, 2)) for w in weights]).sum(0)
    grads = stacked_mlp_backward(params, acts, (2.0 / targets.shape[-1]) * err.unsqueeze(-1))
    for j in range(0, len(grads), 2):
        grads[j] = grads[j] + (2.0 * l2) * params[j]
    return grads, losses


def critic_pair_gradients(
    theta: torch.Tensor, obs: torch.Tensor, targets: torch.Tensor, shapes: tuple, l2: float,
) -> tuple[list[torch.Tensor], torch.Tensor]:
    """Both critics' losses and gradients on a minibatch, not yet clipped: (gradients, losses).

    :func:`stacked_critic_gradients` of the flat pair ``theta`` laid out as ``shapes``;
    ``targets`` is ``(2, B)`` (reward then cost lambda-returns).
    """
    return stacked_critic_gradients(unflatten(theta, shapes), obs, targets, l2)


def critic_pair_update_(
    state: AdamState, obs: torch.Tensor, targets: torch.Tensor, schedule: torch.Tensor,
    settings: CriticSettings,
) -> torch.Tensor:
    """:meth:`safecl.agents.base.Agent.critic_step` on the flat critic pair: returns both losses, steps ``state``.

    :func:`critic_pair_gradients`, each critic clipped on its own norm, then Adam with
    ``schedule``, one row of :meth:`FlatAdam.schedule`.
    """
    grads, losses = critic_pair_gradients(state.theta, obs, targets, settings.shapes, settings.l2)
    grad = torch.cat([g.reshape(-1) for g in clip_grad_norms(grads, settings.max_grad_norm)])
    adam_update_(state, grad, schedule[0], schedule[1], settings.adam)
    return losses


def critic_minibatch_update_(
    mb: torch.Tensor, schedule: torch.Tensor, state: AdamState, settings: CriticSettings,
) -> torch.Tensor:
    """:func:`critic_pair_update_` on a packed minibatch: observation, reward and cost return."""
    return critic_pair_update_(state, mb[:, :-2], mb[:, -2:].t(), schedule, settings)


def critic_minibatch_updates_(mbs: torch.Tensor, schedules: torch.Tensor, *rest: Any) -> torch.Tensor:
    """:func:`critic_minibatch_update_` on ``k`` consecutive minibatches ``(k, B, F)``: ``(k, 2)``."""
    return torch.stack([critic_minibatch_update_(mbs[j], schedules[j], *rest)
                        for j in range(mbs.shape[0])])


class CriticPair:
    """Both critics as one :class:`~safecl.fast.networks.StackedMLP` (k = 2) with their Adam state.

    An update runs :meth:`begin`, then shuffled passes of minibatch steps (:meth:`run_pass`,
    whose losses :meth:`pass_sums` returns in order), then :meth:`end`. With
    ``TrainConfig.processes >= 2`` the passes run in a second process (:class:`CriticProcess`)
    while this one goes on with the actor's steps; PPO in one process instead fuses each
    critic step into its minibatch step (:func:`safecl.fast.ppo.ppo_minibatch_update_`), and so
    does PPO with ``grad_clip="joint"`` (``allow_remote=False``), whose clip needs the actor's
    and the critics' gradients together.
    """

    def __init__(self, model: ActorCritic, optimizers: Sequence[torch.optim.Optimizer],
                 cfg: TrainConfig, minibatch_size: int, allow_remote: bool = True) -> None:
        nets = [model.reward_critic.net, model.cost_critic.net]
        obs_dim = nets[0][0].in_features
        self.net = StackedMLP([obs_dim, *cfg.hidden_sizes, 1], k=2)
        slots = [(optimizers[net], p, index, net) for p, index, net in self.net.slots(nets)]
        self.adam = FlatAdam(self.net.layout, slots)
        self.settings = CriticSettings(self.net.layout.shapes, cfg.critic_l2, cfg.max_grad_norm,
                                       self.adam.settings)
        """The constants of :func:`critic_minibatch_update_`."""
        self.compiled = cfg.compute_backend == "compiled"
        self.unroll = UNROLL if self.compiled else 1
        self.steps = CompiledStep(critic_minibatch_updates_, self.compiled)
        self.remote = allow_remote and cfg.processes is not None and cfg.processes >= 2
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
        for perm, schedule in passes:
            self._results.append(run_minibatches(self.steps, self._data[perm], minibatch_size,
                                                 schedule, self.unroll, self.adam.state, self.settings))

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


def _critic_process_main(conn: Any, settings: CriticSettings, compiled: bool, unroll: int,
                         warmup_shapes: Sequence[tuple[int, int, int]]) -> None:
    """The loop of :class:`CriticProcess`'s process: begin, passes, end, until close.

    Compiled, it first runs each minibatch-block shape of a pass once on scratch tensors, so that
    the compilation is done before the first update needs it.
    """
    helper_process_setup()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)  # this process only updates critics: see safecl.fast.base.subnormals_flushed
    steps = CompiledStep(critic_minibatch_updates_, compiled)
    state = AdamState(torch.zeros(0), torch.zeros(0), torch.zeros(0))
    data = torch.zeros(0)
    with torch.no_grad():
        if compiled:
            size = sum(math.prod(shape) for shape in settings.shapes)
            for shape in dict.fromkeys(warmup_shapes):
                scratch = AdamState(*(torch.zeros(size) for _ in range(3)))
                steps(torch.zeros(shape), torch.ones(shape[0], 2), scratch, settings)
        try:
            while True:
                message = conn.recv()
                try:
                    if message[0] == "begin":
                        state = AdamState(*(torch.from_numpy(a) for a in message[1]))
                        data = torch.from_numpy(message[2])
                    elif message[0] == "passes":
                        minibatch_size, passes = message[1:]
                        for perm, schedule in passes:
                            sums = run_minibatches(steps, data[torch.from_numpy(perm)], minibatch_size,
                                                   torch.from_numpy(schedule), unroll, state, settings)
                            conn.send(("ok", sums.numpy()))
                    elif message[0] == "end":
                        conn.send(("ok", [t.numpy() for t in state]))
                    else:
                        return
                except Exception:  # noqa: BLE001 - reported to the parent, which raises
                    conn.send(("error", traceback.format_exc()))
        except (EOFError, ConnectionError):  # the owner exited without closing (or was killed first)
            return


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

    def __init__(self, settings: CriticSettings, compiled: bool, unroll: int,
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
        self._conn.send(("begin", [flat.numpy() for flat in adam.state], data.numpy()))

    def run_passes(self, passes: Sequence[tuple[torch.Tensor, torch.Tensor]],
                   minibatch_size: int) -> None:
        """Send passes ``(perm, schedule)`` in one message; each pass's sums come back alone."""
        self._conn.send(("passes", minibatch_size,
                         [(perm.numpy(), schedule.contiguous().numpy()) for perm, schedule in passes]))

    def pass_sums(self) -> torch.Tensor:
        return torch.from_numpy(self._reply())

    def end(self, adam: FlatAdam) -> None:
        self._conn.send(("end",))
        for flat, value in zip(adam.state, self._reply()):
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
