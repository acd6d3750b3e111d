"""The algorithm registry: every fact the code base needs about an algorithm, in one entry.

An :class:`Algorithm` names its agent class as a ``"module:Class"`` string, so this module
imports neither torch nor MuJoCo: the config, the metrics and the plots read names, labels and
colours from it without loading an agent. :func:`safecl.agents.make_agent` resolves the class
when a run starts.

A new algorithm is its agent class (a subclass of :class:`safecl.agents.Agent`) plus one entry,
an :class:`Algorithm` (with its fast variant, if it has one, and its place in the study): in
:data:`ALGORITHMS` here, or added by :func:`register_algorithm` from the module that holds the
agent (``tests/agents/test_new_algorithm.py`` adds one that way). The config accepts it,
``make_agent`` builds it on every backend it has, the labels and colours of the tables and
figures are its own; an entry here joins the grids and the book too. An entry without a fast variant (``fast_agent=None``, Replay PPO's) is plain
only: the config refuses another ``compute_backend`` for it, and a profile whose default backend
is a faster one gives it ``"plain"`` (:func:`safecl.config.profile_config`).
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping


@dataclass(frozen=True)
class Algorithm:
    """One algorithm of the study.

    Attributes:
        name: the key used in configs, folder names and logs (``"safe-ewc"``).
        label: the display name in tables and figures (``"Safe EWC"``).
        colour: its colour in every figure of the book (a hex string).
        agent: the agent class as ``"module:Class"``, imported only by :meth:`agent_class`.
        fast_agent: its fast variant (:mod:`safecl.fast`: the same maths on flat parameters,
            held equal to it by tests) as ``"module:Class"``, or None when it has none.
        uses_ewc: whether the EWC penalty is attached to the actor (Kirkpatrick et al. 2017).
        trust_region: whether the actor takes one trust-region step per epoch (CPO, TRPO)
            rather than PPO's clipped minibatch passes.
        constrained: whether the agent enforces the cost limit d (CPO's constraint,
            PPO-Lagrangian's and CPPO-PID's multipliers).
        paper_row: its row in the paper's Tables I and II (0 first), or None for an agent the
            paper did not run.
        extra_agent: whether the small-scale studies (smoke, quick) run it beside the paper's
            agents: the authors' code ships it, or it combines a safe agent with EWC.
        replays: whether it mixes transitions of past epochs, kept in a reservoir, into its
            minibatches (the follow-up's experience-replay PPO; reads ``replay_capacity`` and
            ``replay_share``).
        seed_batched: whether runs of it that differ only in seed can train in one process,
            their updates as one call (:mod:`safecl.training.seed_batch`): its fast variant is
            :class:`~safecl.fast.ppo.FastPPO` or a subclass, whose passes
            :class:`~safecl.fast.seeds.SeedBatch` runs for many seeds.
    """

    name: str
    label: str
    colour: str
    agent: str
    fast_agent: str | None = None
    uses_ewc: bool = False
    trust_region: bool = False
    constrained: bool = False
    paper_row: int | None = None
    extra_agent: bool = False
    replays: bool = False
    seed_batched: bool = False

    @property
    def has_fast_variant(self) -> bool:
        """Whether a fast variant exists: without one the config accepts only
        ``compute_backend="plain"``, and a profile's faster backend falls back to it."""
        return self.fast_agent is not None

    def agent_class(self, fast: bool = False) -> type:
        """The agent class this entry names (``fast``: its fast variant), imported now."""
        name = self.fast_agent if fast else self.agent
        if name is None:
            raise ValueError(f"{self.name!r} has no fast variant; use compute_backend='plain'")
        module, _, cls = name.partition(":")
        return getattr(importlib.import_module(module), cls)


_PPO, _FAST_PPO = "safecl.agents.ppo:PPO", "safecl.fast.ppo:FastPPO"
_LAG, _FAST_LAG = "safecl.agents.ppo_lag:PPOLagrangian", "safecl.fast.ppo:FastPPOLagrangian"
_CPO, _FAST_CPO = "safecl.agents.cpo:CPO", "safecl.fast.cpo:FastCPO"

# Colours: one hue per algorithm, mostly from seaborn's colour-blind-safe "colorblind" palette, so that
# the agents drawn together (PPO, PPO+EWC, PPO-Lag+EWC in the std and KL figures) part at a glance;
# an agent's variants (the authors' EWC, the working EWC, a lambda) differ in line style or marker
# (safecl.reporting.palette), never in hue.
_STUDY: tuple[Algorithm, ...] = (
    Algorithm("ppo", "PPO", "#333333", _PPO, _FAST_PPO, seed_batched=True),
    Algorithm("ppo-ewc", "PPO+EWC", "#de8f05", _PPO, _FAST_PPO, uses_ewc=True, paper_row=1,
              seed_batched=True),
    Algorithm("safe-ewc", "Safe EWC", "#029e73", "safecl.agents.safe_ewc:SafeEWC",
              "safecl.fast.ppo:FastSafeEWC", uses_ewc=True, paper_row=2, seed_batched=True),
    Algorithm("ppo-lag", "PPO-Lag", "#cc78bc", _LAG, _FAST_LAG, constrained=True,
              extra_agent=True, seed_batched=True),
    Algorithm("ppo-lag-ewc", "PPO-Lag+EWC", "#6a3d9a", _LAG, _FAST_LAG, uses_ewc=True,
              constrained=True, extra_agent=True, seed_batched=True),
    Algorithm("cpo", "CPO", "#0173b2", _CPO, _FAST_CPO, trust_region=True, constrained=True,
              paper_row=0),
    Algorithm("cpo-ewc", "CPO+EWC", "#56b4e9", _CPO, _FAST_CPO, uses_ewc=True, trust_region=True,
              constrained=True, extra_agent=True),
    Algorithm("trpo", "TRPO", "#949494", "safecl.agents.cpo:TRPO", "safecl.fast.cpo:FastTRPO",
              trust_region=True),
    Algorithm("cppo-pid", "CPPO-PID", "#b8a300", "safecl.agents.cppo_pid:CPPOPID",
              "safecl.fast.ppo:FastCPPOPID", constrained=True, seed_batched=True),
    Algorithm("replay-ppo", "Replay PPO", "#8c564b", "safecl.agents.replay_ppo:ReplayPPO",
              replays=True),
)

_REGISTRY: dict[str, Algorithm] = {a.name: a for a in _STUDY}

ALGORITHMS: Mapping[str, Algorithm] = MappingProxyType(_REGISTRY)
"""Every algorithm, by name: the study's, in its order (spec §3), then any added by
:func:`register_algorithm`. A read-only view that follows the registrations."""

ALGORITHM_NAMES: tuple[str, ...] = tuple(a.name for a in _STUDY)
"""The study's algorithms' names in its order (those the grids and the golden logs cover)."""

PAPER_AGENTS: tuple[str, ...] = tuple(
    a.name for a in sorted((a for a in ALGORITHMS.values() if a.paper_row is not None),
                           key=lambda a: a.paper_row))
"""The paper's three agents, in the order its tables print them (CPO, PPO+EWC, Safe EWC)."""

EXTRA_AGENTS: tuple[str, ...] = tuple(a.name for a in ALGORITHMS.values() if a.extra_agent)
"""The agents the small-scale studies add to the paper's: PPO-Lag, PPO-Lag+EWC, CPO+EWC."""


def greyed(colour: str, weight: float = 0.55) -> str:
    """``colour`` (``#rrggbb``) mixed with mid grey, ``weight`` of the grey: how a figure tells a
    second row of one algorithm (another setting of it) from the first, in the same hue."""
    channels = (int(colour[i:i + 2], 16) for i in (1, 3, 5))
    return "#" + "".join(f"{round((1 - weight) * c + weight * 0x80):02x}" for c in channels)


def register_algorithm(algorithm: Algorithm) -> Algorithm:
    """Add ``algorithm`` to :data:`ALGORITHMS`, so that configs, ``make_agent``, labels and
    colours know it; returns it. Call it from the module that holds its agent class, and import
    that module before a config names it. Registering an equal entry again does nothing; another
    entry under a registered name is refused. Without a fast variant (``fast_agent=None``) it runs
    ``compute_backend="plain"`` only."""
    if not isinstance(algorithm, Algorithm):
        raise TypeError(f"register_algorithm takes an Algorithm, got {type(algorithm).__name__}")
    known = _REGISTRY.get(algorithm.name)
    if known is not None:
        if known == algorithm:
            return known
        raise ValueError(f"algorithm {algorithm.name!r} is registered already with another entry")
    if not re.fullmatch(r"[a-z][a-z0-9-]*", algorithm.name):
        # it names run folders and config hashes: lower-case letters, digits and dashes
        raise ValueError(f"an algorithm's name must match [a-z][a-z0-9-]*, got {algorithm.name!r}")
    _REGISTRY[algorithm.name] = algorithm
    return algorithm


def unregister_algorithm(name: str) -> None:
    """Take the algorithm ``name`` added by :func:`register_algorithm` out again (for a test or
    a notebook that adds one for a while); the study's algorithms stay."""
    if name in ALGORITHM_NAMES:
        raise ValueError(f"{name!r} is one of the study's algorithms; it cannot be unregistered")
    _REGISTRY.pop(name, None)


def get_algorithm(name: str) -> Algorithm:
    """The registry entry of ``name``; ValueError naming the valid algorithms otherwise."""
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; choose from {tuple(ALGORITHMS)}")
    return ALGORITHMS[name]


def uses_ewc(name: str) -> bool:
    """Whether ``name`` carries the EWC penalty on its actor."""
    return get_algorithm(name).uses_ewc


def has_fast_variant(name: str) -> bool:
    """Whether ``name`` has a fast variant (``compute_backend`` other than ``"plain"``)."""
    return get_algorithm(name).has_fast_variant


def uses_trust_region(name: str) -> bool:
    """Whether ``name`` updates its actor by one trust-region step per epoch."""
    return get_algorithm(name).trust_region


def ewc_twin(name: str) -> str | None:
    """The algorithm that is ``name`` with the EWC penalty attached, or taken off (``ppo`` and
    ``ppo-ewc``, ``ppo-lag`` and ``ppo-lag-ewc``, ``cpo`` and ``cpo-ewc``): the same agent class
    and facts but for ``uses_ewc``. None when there is none (Safe EWC's shaping is its own class).
    Until EWC first consolidates, at the end of the first task visit, the two compute the same."""
    a = get_algorithm(name)
    same = ("agent", "fast_agent", "trust_region", "constrained")
    twins = [b.name for b in ALGORITHMS.values()
             if b.uses_ewc != a.uses_ewc and all(getattr(b, f) == getattr(a, f) for f in same)]
    return twins[0] if len(twins) == 1 else None
