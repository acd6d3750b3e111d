"""What an evaluation measures when its environment keeps an observation normaliser of its own.

The authors' lambda runs (``ppo_ewc_lambda.py`` in their repository, at the commit the book reads
their logs from) evaluate the leg task in an environment made apart from the training one, and
each environment they make standardises its observations with running statistics of its own,
updated on every observation it returns (Gymnasium's ``NormalizeObservation``). Nothing copies the
training statistics into the evaluation environment. So their leg evaluation standardises with
statistics gathered from the evaluation episodes alone: one sampled episode per epoch, during
nominal by a policy that is learning nominal and falls over on the leg-less body. Their training
return on ``back`` reaches over a thousand while that evaluation stays below zero.

This module replays that protocol with our own runs (a run of ``nominal`` then ``back``, its
snapshots at the end of each visit), so that the book can say whether a private normaliser alone
turns a policy that has learnt ``back`` into one that scores like theirs:

1. **warm-up**: :data:`WARMUP_EPISODES` episodes of the end-of-nominal snapshot on ``back``, its
   actions sampled, its inputs standardised with :class:`RunningMoments` that start empty and take
   in every observation before it is used (one episode per epoch of their nominal visit);
2. **private**: :data:`EPISODES` episodes of the end-of-back snapshot on ``back`` with those
   moments, still updated (their back visit);
3. **own**: the end-of-back snapshot on the same starts with the statistics training left it.

The warm-up uses the final nominal policy where theirs changes from epoch to epoch, so it is a
replay of the mechanism, not of their runs. The slow part (evaluations) runs once per run and is
kept as ``<results>/derived/private-normaliser/<run>.csv``; :func:`summary` is pure.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from safecl.acting.evaluate import episode_seed
from safecl.analysis import derived as DV
from safecl.acting.policy import Policy, load_policy

WARMUP_EPISODES = 50
"""Episodes of the nominal snapshot that fill the private statistics: one per epoch of the
authors' nominal visit (50 epochs)."""
EPISODES = 50
"""Episodes of the back snapshot with the private statistics (one per epoch of their back
visit); the same number with its own statistics, on the same starts."""
LAST = 10
"""The summary's returns are the means over each phase's last this many episodes, the
statistics then nearest to where the authors' runs end."""
TASK = "back"
PHASES = ("warm-up", "private", "own")
COLUMNS = ("phase", "episode", "return")


class RunningMoments:
    """Running mean and (population) variance of observations, as Gymnasium's ``RunningMeanStd``
    keeps them: start at mean 0, variance 1 and a count of 1e-4; each observation x updates them
    by the pairwise rule with delta = x - mean, n = count + 1:
    mean += delta / n, var = (var * count + delta^2 * count / n) / n, count = n."""

    def __init__(self, dim: int):
        self.mean = np.zeros(dim)
        self.var = np.ones(dim)
        self.count = 1e-4

    def update(self, x: np.ndarray) -> None:
        delta = np.asarray(x, dtype=np.float64) - self.mean
        total = self.count + 1.0
        self.mean = self.mean + delta / total
        self.var = (self.var * self.count + delta**2 * self.count / total) / total
        self.count = total


def episode_return(policy: Policy, env, seed: int, moments: RunningMoments | None = None) -> float:
    """One episode of ``policy`` from ``reset(seed=seed)``, its actions sampled; with ``moments``,
    every observation first updates them and is then standardised with them (the policy's own
    statistics are replaced), else with the policy's own."""
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        if moments is not None:
            moments.update(obs)
            policy.obs_mean, policy.obs_var = moments.mean, moments.var
        obs, reward, terminated, truncated, _ = env.step(policy.act(obs, deterministic=False))
        total += float(reward)
        done = bool(terminated or truncated)
    return total


def replay_run(run_dir: str | Path, warmup: int = WARMUP_EPISODES,
               episodes: int = EPISODES) -> pd.DataFrame:
    """The three phases of the module docstring for one finished run of ``nominal`` then
    ``back``: one row per episode, columns :data:`COLUMNS`. Each phase's episode k starts from
    the same reset seed (:func:`~safecl.acting.evaluate.episode_seed` of the run's seed)."""
    from safecl.envs import make_env

    nominal, back = load_policy(run_dir, "visit0-nominal"), load_policy(run_dir, "visit1-back")
    private_back = dataclasses.replace(back)  # its statistics are replaced, not written into
    seed = int(back.info.get("seed", 0))
    for k, policy in enumerate((nominal, private_back, back)):
        policy.seed(episode_seed(seed, TASK, 1_000_000 + k))
    env = make_env(back.robot, TASK, **back.env_kwargs())
    moments = RunningMoments(back.obs_dim)
    rows = []
    try:
        for k in range(warmup):
            rows.append(("warm-up", k, episode_return(nominal, env, episode_seed(seed, TASK, k), moments)))
        for k in range(episodes):
            start = episode_seed(seed, TASK, warmup + k)
            rows.append(("private", k, episode_return(private_back, env, start, moments)))
            rows.append(("own", k, episode_return(back, env, start)))
    finally:
        env.close()
    return pd.DataFrame(rows, columns=list(COLUMNS))


def summary(frame: pd.DataFrame, last: int = LAST) -> dict[str, float]:
    """Per phase, the mean return over its last ``last`` episodes (fewer if it has fewer)."""
    out = {}
    for phase in PHASES:
        values = frame.loc[frame["phase"] == phase].sort_values("episode")["return"].to_numpy()
        out[phase] = float(values[-last:].mean()) if len(values) else float("nan")
    return out


KIND = "private-normaliser"
"""Its folder under ``<results>/derived/`` (:mod:`safecl.analysis.derived`)."""


def derived_path(results: str | Path, run_dir: str | Path) -> Path:
    """``<results>/derived/private-normaliser/<the run's path below results>.csv``."""
    return DV.derived_path(results, KIND, run_dir)


def cached_replay(results: str | Path, run_dir: str | Path, compute: bool = False) -> pd.DataFrame | None:
    """The replay of ``run_dir`` from its CSV; with ``compute``, replayed and written first where
    the CSV is missing. None when missing and not computed."""
    return DV.cached_frame(results, KIND, run_dir, (lambda: replay_run(run_dir)) if compute else None)


def control_folders(profile: str, results: str | Path) -> list[Path]:
    """The finished runs replayed: the EWC frontier's control (PPO on ``nominal`` then ``back``,
    :data:`~safecl.studies.ewc_frontier.CONTROL`), one per seed."""
    from safecl.runfolder import run_status
    from safecl.studies import ewc_frontier as EF

    folders = [spec.folder(results) for spec in EF.control_specs(EF.frontier_runs(profile))]
    return [f for f in folders if f.is_dir() and run_status(f).get("state") == "finished"]


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m safecl.analysis.private_normaliser``: replay every finished control run."""
    import argparse

    from tqdm.auto import tqdm

    parser = argparse.ArgumentParser(
        prog="python -m safecl.analysis.private_normaliser",
        description="Replay the authors' leg evaluation (an environment whose observation "
        "normaliser learns from the evaluation episodes alone) with the EWC frontier's PPO runs: "
        f"{WARMUP_EPISODES} sampled episodes of the nominal snapshot on back, then {EPISODES} of the "
        "back snapshot with those statistics and as many with its own; kept as "
        "<results>/derived/private-normaliser/<run>.csv, runs already replayed skipped.")
    parser.add_argument("--profile", default="paper", help="the study's profile (default paper)")
    parser.add_argument("--results", default=None, help="results folder (default results/<profile>)")
    args = parser.parse_args(argv)
    results = Path(args.results or f"results/{args.profile}")
    todo = [f for f in control_folders(args.profile, results) if not derived_path(results, f).exists()]
    for folder in tqdm(todo, unit="run", desc="private normaliser"):
        cached_replay(results, folder, compute=True)
    print(f"{len(todo)} run(s) replayed into {results / 'derived' / 'private-normaliser'}")


if __name__ == "__main__":
    main()
