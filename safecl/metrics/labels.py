"""Names and display labels of agents, robots and metrics.

The tables, figures and reports all print an agent as "PPO+EWC" and compare it by its key
``"ppo-ewc"``; this module is the one place that maps between the two, so a log named
``ppo_ewc_cheetah3``, a config saying ``"PPO+EWC"`` and a table row meet under one key.
"""

from __future__ import annotations

import re
from types import MappingProxyType
from typing import Any, Callable, Iterator, Mapping

from safecl.algorithms import ALGORITHMS
from safecl.metrics.definitions import METRIC_DEFINITIONS

#: Display name of each metric key (:data:`safecl.metrics.definitions.METRIC_DEFINITIONS`).
METRIC_LABELS: Mapping[str, str] = MappingProxyType({m.key: m.label for m in METRIC_DEFINITIONS})
#: Which direction is better, per metric ("lower" or "higher").
METRIC_BETTER: Mapping[str, str] = MappingProxyType({m.key: m.better for m in METRIC_DEFINITIONS})


class RegistryView(Mapping):
    """A read-only mapping of each entry of a registry to one fact of it, read at each look-up, so
    that an entry registered later is in it too. ``entries`` gives the registry (a mapping of
    names to entries), ``fact`` an entry's value; ``aliases`` gives, per entry, more keys for the
    same value (an agent's display name beside its key)."""

    def __init__(self, entries: Callable[[], Mapping[str, Any]], fact: Callable[[Any], Any],
                 aliases: Callable[[Any], tuple[str, ...]] = lambda entry: ()) -> None:
        self._entries, self._fact, self._aliases = entries, fact, aliases

    def _items(self) -> dict[str, Any]:
        entries = self._entries()
        return {**{name: self._fact(e) for name, e in entries.items()},
                **{alias: self._fact(e) for e in entries.values() for alias in self._aliases(e)}}

    def __getitem__(self, key: str) -> Any:
        return self._items()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items())

    def __len__(self) -> int:
        return len(self._items())

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._items()!r})"


def _robot_specs() -> Mapping[str, Any]:
    from safecl.envs.robots import ROBOT_SPECS  # MuJoCo's import, at the first look-up only

    return ROBOT_SPECS


#: Display names of the agents, by key (:data:`safecl.algorithms.ALGORITHMS`).
AGENT_LABELS: Mapping[str, str] = RegistryView(lambda: ALGORITHMS, lambda a: a.label)
#: Display names of the robots, by name: each :class:`~safecl.envs.robots.RobotSpec`'s ``label``
#: (:data:`safecl.envs.robots.ROBOT_SPECS`, imported at the first look-up).
ROBOT_LABELS: Mapping[str, str] = RegistryView(_robot_specs, lambda spec: spec.label)

AUTHORS_EWC, WORKING_EWC = "authors' EWC", "working EWC"
"""How the book names an EWC agent's two penalties: the authors' (anchors still attached to the
autograd graph, no gradient) and the working one (frozen anchors, Kirkpatrick et al. 2017)."""
#: The name of each ``ewc_anchor`` value (:attr:`safecl.config.TrainConfig.ewc_anchor`).
ANCHOR_LABELS: Mapping[str, str] = MappingProxyType({"live": AUTHORS_EWC, "frozen": WORKING_EWC})

CF_EWC = "CF-EWC"
"""The name of PPO+EWC with the cost-weighted Fisher (``ewc_fisher = "cost-weighted"``), the
follow-up paper's name for that agent (Coursey et al., arXiv:2604.19737)."""
#: How a label names each ``ewc_fisher`` value on an EWC agent other than PPO+EWC (the uniform
#: Fisher, the one every EWC agent had before the field, goes unnamed).
FISHER_LABELS: Mapping[str, str] = MappingProxyType({"uniform": "", "cost-weighted": "cost-weighted Fisher"})


def agent_key(name: str) -> str:
    """Normalise an agent name: ``"PPO+EWC"``, ``"ppo_ewc"`` and ``"ppo-ewc"`` all give ``"ppo-ewc"``."""
    s = str(name).strip().lower()
    s = re.sub(r"[\s_+]+", "-", s)
    s = re.sub(r"-{2,}", "-", s).strip("-")
    return s


def agent_label(name: str) -> str:
    """Display name of an agent (``"safe-ewc"`` -> ``"Safe EWC"``); unknown names pass through."""
    return AGENT_LABELS.get(agent_key(name), str(name))


def metric_heading(metric: str) -> str:
    """A metric's label with an arrow saying which way is better (``"Total Cost ↓"``)."""
    label = METRIC_LABELS.get(metric, metric)
    better = METRIC_BETTER.get(metric)
    if better is None:
        return label
    return f"{label} {'↓' if better == 'lower' else '↑'}"
