"""A study as a declarative grid of runs, and the run cache shared by the CLI and the book.

A :class:`RunSpec` is one fully resolved :class:`~safecl.config.TrainConfig` plus a readable name.
Its results folder is ``<results>/<group>/<robot>/<algo>/seed<k>-<hash>`` (group ``study`` or
``lambda``), where ``hash`` is
:func:`~safecl.identity.config_hash` of the whole config: a finished folder is reused, a
half-finished one resumed, and a changed config gets a new folder (the old run is kept, never
overwritten). The paper's study is robots x algorithms x seeds on the 8-task sequence; the lambda
study is PPO+EWC on HalfCheetah {nominal, back} for each lambda, evaluated every epoch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

from safecl.config import COMMA_LIST_FIELDS, PROFILES, TrainConfig, parse_override, profile_config
from safecl.identity import LOGGING_FIELDS, SPEED_FIELDS, config_hash
from safecl.algorithms import ALGORITHM_NAMES, EXTRA_AGENTS, PAPER_AGENTS
from safecl.study import PAPER_LAMBDAS, ROBOTS

STUDY_ALGOS = PAPER_AGENTS + EXTRA_AGENTS
DEFAULT_SEEDS = {"smoke": (0,), "quick": (0, 1), "paper": (0, 1, 2, 3, 4)}
DEFAULT_ALGOS = {"smoke": STUDY_ALGOS, "quick": STUDY_ALGOS, "paper": PAPER_AGENTS}
"""The agents a profile's study runs: at paper scale the paper's three (30 runs, hours each);
at the small scales also the extra agents."""


@dataclass(frozen=True)
class RunSpec:
    """One run of a study: its name, its config and (derived) its cache folder."""

    name: str
    config: TrainConfig
    group: str = "study"
    """Top-level folder of the run in the results tree: ``study`` or ``lambda``."""
    fork_from: RunSpec | None = None
    """A run whose first epochs are this run's (:mod:`safecl.grid.fork`): before this run
    starts afresh, the grid forks it from the checkpoint that run kept
    (``fork_from.config.keep_checkpoint``), where that checkpoint exists."""

    @property
    def hash(self) -> str:
        return config_hash(self.config)

    def folder(self, results: str | Path) -> Path:
        c = self.config
        return Path(results) / self.group / c.robot / c.algo / f"seed{c.seed}-{self.hash}"


def unique_specs(groups) -> list[RunSpec]:
    """The specs of ``groups`` (lists of specs) in order, each run (config hash) once, at its
    first place."""
    return list({spec.hash: spec for specs in groups for spec in specs}.values())


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-4"`` -> (0, 1, 2, 3, 4); ``"0,2"`` -> (0, 2)."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise ValueError(f"malformed seeds {text!r}; use e.g. 0-4 or 0,1,3") from None
    if not seeds or any(s < 0 for s in seeds):
        raise ValueError(f"malformed seeds {text!r}; seeds are non-negative integers")
    return tuple(dict.fromkeys(seeds))


def _check_choices(values: Iterable[str], valid: Sequence[str], what: str) -> tuple[str, ...]:
    values = tuple(values)
    for v in values:
        if v not in valid:
            raise ValueError(f"unknown {what} {v!r}; choose from {tuple(valid)}")
    if not values:
        raise ValueError(f"no {what} given; choose from {tuple(valid)}")
    return values


SWEEP_REFUSED = ("robot", "algo", "seed")
"""Fields a sweep may not vary: the grid's own axes (``--robots``, ``--algos``, ``--seeds``)."""


def parse_sweep(text: str) -> tuple[str, tuple[tuple[str, Any], ...]]:
    """``KEY=v1,v2,...`` -> ``(KEY, ((text1, value1), (text2, value2), ...))``, each value read
    as ``--set KEY=v`` reads it (:func:`~safecl.config.parse_override`).

    A field whose value is itself a comma list (``tasks``, ``hidden_sizes``) takes its values
    separated by ``;``: ``hidden_sizes=64,64;32,32``. A sweep varies what a run computes, so the
    grid's axes and the fields outside the config hash are refused, and so are repeated values:
    each value must name other run folders.
    """
    if "=" not in text:
        raise ValueError(f"sweep {text!r} is not of the form KEY=v1,v2,...")
    key, raw = (part.strip() for part in text.split("=", 1))
    if key in SWEEP_REFUSED:
        raise ValueError(f"sweep {key!r}: use --{key}s to vary the grid's {key}s")
    if key == "extra_tasks":
        raise ValueError("sweep 'extra_tasks': its values are JSON objects; give each with "
                         "--set extra_tasks=... in a grid call of its own")
    if key in SPEED_FIELDS or key in LOGGING_FIELDS:
        raise ValueError(f"sweep {key!r}: the field is not part of a run's identity, so every "
                         "value would train the same runs")
    texts = [t.strip() for t in raw.split(";" if key in COMMA_LIST_FIELDS else ",")]
    if any(not t for t in texts):
        raise ValueError(f"sweep {text!r}: an empty value; separate the values by "
                         f"{'; (the field is a comma list)' if key in COMMA_LIST_FIELDS else 'commas'}")
    values = tuple((t, parse_override(f"{key}={t}")[1]) for t in texts)
    if len({repr(v) for _, v in values}) < len(values):
        raise ValueError(f"sweep {text!r}: a value is repeated")
    return key, values


def swept(specs: Sequence[RunSpec], key: str, text: str) -> list[RunSpec]:
    """``specs`` with `` key=text`` added to their names: the runs of one value of a sweep."""
    return [dataclasses.replace(spec, name=f"{spec.name} {key}={text}") for spec in specs]


def study_specs(
    profile: str,
    robots: Sequence[str] = ROBOTS,
    algos: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    **overrides,
) -> list[RunSpec]:
    """The main study: every (robot, algorithm, seed) on the profile's task sequence (by default
    the profile's agents, :data:`DEFAULT_ALGOS`, and seeds, :data:`DEFAULT_SEEDS`)."""
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; choose from {tuple(PROFILES)}")
    robots = _check_choices(robots, ROBOTS, "robot")
    algos = _check_choices(DEFAULT_ALGOS[profile] if algos is None else algos, ALGORITHM_NAMES, "algorithm")
    seeds = DEFAULT_SEEDS[profile] if seeds is None else tuple(seeds)
    return [
        RunSpec(f"{robot}/{algo}/seed{seed}",
                profile_config(profile, robot=robot, algo=algo, seed=seed, **overrides))
        for robot in robots for algo in algos for seed in seeds
    ]


def lambda_specs(profile: str, lambdas: Sequence[float] = PAPER_LAMBDAS, seed: int = 0,
                 **overrides) -> list[RunSpec]:
    """The lambda study: PPO+EWC on HalfCheetah {nominal, back}, evaluated every epoch, one run
    per EWC strength lambda.

    With frozen anchors (the working penalty), unless ``overrides`` say otherwise: with the
    authors' live anchors the penalty has no gradient and lambda changes nothing the agent
    learns, so all six runs would be one run (the authors' own lambda runs differ only by float
    rounding: their penalty's two gradient terms cancel up to the rounding of their sum). The
    live agent's first two visits are the study's PPO+EWC runs.
    """
    overrides = {"ewc_anchor": "frozen", **overrides}
    return [
        RunSpec(f"lambda/{lam:g}",
                profile_config(profile, robot="halfcheetah", algo="ppo-ewc", seed=seed,
                               tasks=("nominal", "back"), ewc_lambda=float(lam), eval_every=1,
                               **overrides),
                group="lambda")
        for lam in lambdas
    ]


def run_order(specs: Sequence[RunSpec]) -> list[RunSpec]:
    """The order a grid trains ``specs`` in: robot by robot in :data:`~safecl.study.ROBOTS`
    order (HalfCheetah, whose epochs cost about a third of the Ant's, first), and within a
    robot the study's runs before the lambda study's, each in the given order. A study stopped
    part-way so has whole robots finished, and the HalfCheetah chapters and the lambda chapter
    complete, as early as possible."""
    rank = {robot: i for i, robot in enumerate(ROBOTS)}
    return sorted(specs, key=lambda s: (rank.get(s.config.robot, len(rank)), s.group != "study"))
