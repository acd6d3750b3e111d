"""The fast backend: each agent's maths on flat parameter vectors, chosen by ``compute_backend``.

The plain agents (:mod:`safecl.agents`) are the reference, written for reading. With
``TrainConfig.compute_backend`` set, :func:`safecl.agents.make_agent` builds instead the agent's
fast variant, which its registry entry names (``Algorithm.fast_agent`` in
:data:`safecl.algorithms.ALGORITHMS`): a small subclass that overrides how a hook is computed, not
what. The same minibatches, Adam steps, clipping and early stops; results agree with the plain
agents to float rounding.

============================ ================================================================
module                       what
============================ ================================================================
:mod:`.base`                 :class:`~.base.FastAgent`, what every variant changes: the acting
                             policy, the EWC Fisher, the critics' pair, subnormals flushed
:mod:`.ppo`                  PPO's minibatch passes as one function per minibatch, gradients
                             written out (also Safe EWC and PPO-Lagrangian)
:mod:`.cpo`                  CPO's and TRPO's Fisher-vector product in closed form
:mod:`.critics`              both critics as one stacked pair; their steps in a second process
:mod:`.steps`                Adam and gradient clipping on flat vectors, ``torch.compile``
:mod:`.networks`             stacked MLPs with a hand-written backward, the fused acting forward
:mod:`.ewc`                  the EWC Fisher by layers
:mod:`.seeds`                the PPO family's minibatch steps for S seeds in one call, stacked
                             on a seed axis (:class:`~.seeds.SeedBatch`, which
                             :mod:`safecl.training.seed_batch` trains with)
============================ ================================================================

``compute_backend="fast"`` runs the minibatch steps eagerly, ``"compiled"`` through
``torch.compile`` (:class:`~.steps.CompiledStep`); ``TrainConfig.processes >= 2`` moves the
critics' steps into a second process (:class:`~.critics.CriticProcess`).
"""

from __future__ import annotations
