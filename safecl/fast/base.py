"""What the fast agents share, whatever their algorithm: :class:`FastAgent`.

``TrainConfig.compute_backend`` (``"fast"``, ``"compiled"``) makes :func:`safecl.agents.make_agent`
build, instead of the plain agent, its variant from this package: the plain class with
:class:`FastAgent` and one algorithm's overrides mixed in before it (:mod:`safecl.fast.ppo`,
:mod:`safecl.fast.cpo`). The variants compute the same maths as the plain agents and keep their
state in the plain agents' modules and optimisers, so checkpoints do not depend on the backend.
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import torch

from safecl.agents.buffer import RolloutBatch
from safecl.fast.critics import CriticPair
from safecl.fast.ewc import diagonal_fisher_by_layers
from safecl.fast.networks import FusedActorCritic


@contextlib.contextmanager
def subnormals_flushed(enabled: bool = True) -> Iterator[None]:
    """Within the block, float arithmetic of this thread treats subnormal numbers as zero.

    Adam's second moments of parameters whose gradients vanish (the Ant's first-layer weights of
    its 84 mostly-zero contact-force inputs) decay by beta2 = 0.999 a step through the subnormal
    range (below 1.2e-38 in float32) for thousands of steps, and CPUs compute on subnormal
    numbers far slower than on ordinary ones. Flushed, such a value becomes 0, which changes
    nothing a float32 parameter can show: sqrt(v) + eps is eps either way, and a step of
    lr * m / eps with |m| < 1.2e-38 is below a float32 parameter's resolution. The fast agents
    run their updates and their Fisher in this block (the plain reference does not, nor does the
    physics, which runs outside it); where the CPU has no such mode (``torch.set_flush_denormal``
    returns False) nothing changes. Blocks nest (a seed batch's update runs its passes in one
    inside its own): only the outermost block's end stops the flushing.
    """
    if not enabled:
        yield
        return
    _flush_depth[0] += 1
    if _flush_depth[0] == 1:
        torch.set_flush_denormal(True)
    try:
        yield
    finally:
        _flush_depth[0] -= 1
        if _flush_depth[0] == 0:
            torch.set_flush_denormal(False)


_flush_depth = [0]
"""How many :func:`subnormals_flushed` blocks this process is inside (its training runs on one thread)."""


class FastAgent:
    """The fast backend's changes common to all algorithms, mixed in before a plain agent class.

    - :meth:`acting_policy`: the fused numpy forward of actor and critics
      (:class:`~safecl.fast.networks.FusedActorCritic`), a snapshot of the networks;
    - :attr:`fisher`: the EWC Fisher by layers (:func:`~safecl.fast.ewc.diagonal_fisher_by_layers`);
    - updates and the Fisher run with subnormal numbers flushed (:func:`subnormals_flushed`);
    - both critics as one flat pair (:attr:`critic_pair`, set by the algorithm's variant), whose
      steps may run in a second process that :meth:`close` stops.
    """

    fisher = staticmethod(diagonal_fisher_by_layers)
    critic_pair: CriticPair

    @property
    def compiled(self) -> bool:
        """Whether the minibatch steps go through ``torch.compile`` (``compute_backend="compiled"``)."""
        return self.cfg.compute_backend == "compiled"

    def acting_policy(self) -> FusedActorCritic:
        return FusedActorCritic(self.model)

    def on_task_end(self, task: str, batch: RolloutBatch) -> None:
        with subnormals_flushed():
            super().on_task_end(task, batch)

    def close(self) -> None:
        self.critic_pair.close()
