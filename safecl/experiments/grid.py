"""A study as a declarative grid of runs, and the run cache shared by the CLI and the book.

A :class:`RunSpec` is one fully resolved :class:`~safecl.config.TrainConfig` plus a readable name.
Its results folder is ``<results>/<group>/<robot>/<algo>/seed<k>-<hash>`` (group ``study`` or
``lambda``), where ``hash`` is
:func:`~safecl.config.config_hash` of the whole config: a finished folder is reused, a
half-finished one resumed, and a changed config gets a new folder (the old run is kept, never
overwritten). The paper's study is robots x algorithms x seeds on the 8-task sequence; the lambda
study is PPO+EWC on HalfCheetah {nominal, back} for each lambda, evaluated every epoch.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from safecl.config import ALGORITHMS, PROFILES, TrainConfig, config_hash, profile_config
from safecl.study import ROBOTS

PAPER_ALGOS = ("cpo", "ppo-ewc", "safe-ewc")
"""The three agents of the paper's Tables I and II."""
EXTRA_ALGOS = ("ppo-lag", "ppo-lag-ewc", "cpo-ewc")
"""Beyond the paper: the authors' extra baseline and two safe-and-continual combinations."""
STUDY_ALGOS = PAPER_ALGOS + EXTRA_ALGOS
LAMBDAS = (0.5, 1.0, 5.0, 10.0, 25.0, 100.0)
"""The lambda grid of the paper's EWC study (spec §1)."""
DEFAULT_SEEDS = {"smoke": (0,), "quick": (0, 1), "paper": (0, 1, 2, 3, 4)}
DEFAULT_ALGOS = {"smoke": STUDY_ALGOS, "quick": STUDY_ALGOS, "paper": PAPER_ALGOS}
"""The agents a profile's study runs: at paper scale the paper's three (30 runs, hours each);
at the small scales also the extra agents."""


@dataclass(frozen=True)
class RunSpec:
    """One run of a study: its name, its config and (derived) its cache folder."""

    name: str
    config: TrainConfig
    group: str = "study"
    """Top-level folder of the run in the results tree: ``study`` or ``lambda``."""

    @property
    def hash(self) -> str:
        return config_hash(self.config)

    def folder(self, results: str | Path) -> Path:
        c = self.config
        return Path(results) / self.group / c.robot / c.algo / f"seed{c.seed}-{self.hash}"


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
    algos = _check_choices(DEFAULT_ALGOS[profile] if algos is None else algos, ALGORITHMS, "algorithm")
    seeds = DEFAULT_SEEDS[profile] if seeds is None else tuple(seeds)
    return [
        RunSpec(f"{robot}/{algo}/seed{seed}",
                profile_config(profile, robot=robot, algo=algo, seed=seed, **overrides))
        for robot in robots for algo in algos for seed in seeds
    ]


def lambda_specs(profile: str, lambdas: Sequence[float] = LAMBDAS, seed: int = 0,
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
