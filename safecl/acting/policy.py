"""Trained policies as small files, and :func:`load_policy` to act with one.

Training keeps, besides ``checkpoints/last.pt`` (everything a resume needs, overwritten every
few epochs), a *policy snapshot* in the run folder's ``policies/``:

- ``policies/visit<k>-<task>.pt`` at the end of every task visit, ``k`` the 0-based position of
  the visit in the sequence (``visit3-front`` is the first front visit of the paper's sequence);
- ``policies/last.pt`` with every checkpoint (the newest policy, also of an unfinished run).

A snapshot holds only what acting needs: the actor's mean network and log-std, the observation
normaliser, the observation clip, the action bounds and where in the run it was taken (robot,
fault model, task, visit, epoch, steps). That is tens of kilobytes (HalfCheetah about 25 KB,
Ant about 50 KB), small enough to commit with a run; it loads with
``torch.load(weights_only=True)``.

:class:`Policy` acts on raw observations: it normalises them as training did (frozen
statistics), runs the actor and maps the action from [-1, 1] onto the environment's bounds,
so ``env.step(policy(obs))`` is all a user writes. By default it takes the Gaussian's mean (the
deterministic policy the training loop evaluates); ``deterministic=False`` samples from it.
"""

from __future__ import annotations

import io
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from safecl.runfolder.files import CONFIG_NAME, POLICY_DIR
LAST = "last"
SNAPSHOT_FORMAT = 1
_NAME_RE = re.compile(r"^visit(?P<index>\d+)-(?P<task>.+)$")


class PolicyNotFoundError(FileNotFoundError):
    """The run folder has no policy snapshot of the requested name."""


def snapshot_name(index: int, task: str) -> str:
    """The file stem of the snapshot at the end of visit ``index`` (0-based) of ``task``."""
    return f"visit{index}-{task}"


@dataclass
class Policy:
    """A trained actor with its observation normaliser, acting on raw observations.

    Call it (or :meth:`act`) with one observation ``(obs_dim,)`` or a batch ``(n, obs_dim)``;
    it returns the action(s) for ``env.step``, already mapped onto the action bounds (not
    clipped, as in training: MuJoCo clamps each control itself). ``deterministic`` (default
    True) takes the Gaussian's mean; ``False`` samples with :attr:`rng` (seed it with
    :meth:`seed`). :attr:`info` says where in the run the snapshot was taken.
    """

    weights: list[np.ndarray]
    """Layer weights as ``(in, out)`` float32 matrices, input layer first."""
    biases: list[np.ndarray]
    log_std: np.ndarray
    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_clip: float
    action_low: np.ndarray
    action_high: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)
    """``robot``, ``algo``, ``seed``, ``fault_model``, ``task``, ``visit``, ``epoch``,
    ``total_steps``, ``max_episode_steps``, ``config_hash``, ``name`` and ``path``."""
    deterministic: bool = True
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    @property
    def obs_dim(self) -> int:
        return self.weights[0].shape[0]

    @property
    def act_dim(self) -> int:
        return self.weights[-1].shape[1]

    @property
    def robot(self) -> str:
        return str(self.info.get("robot"))

    @property
    def name(self) -> str:
        return str(self.info.get("name", LAST))

    def seed(self, seed: int) -> "Policy":
        """Reseed the sampling generator (stochastic actions); returns the policy."""
        self.rng = np.random.default_rng(seed)
        return self

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Observations as the actor saw them in training: standardised, clipped, float32."""
        obs = np.asarray(obs, dtype=np.float64)
        z = (obs - self.obs_mean) / np.sqrt(self.obs_var + 1e-8)
        return np.clip(z, -self.obs_clip, self.obs_clip).astype(np.float32)

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """The actor's mean in [-1, 1] units (before mapping onto the bounds)."""
        h = self.normalize(obs)
        last = len(self.weights) - 1
        for depth, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = h @ w + b
            if depth < last:
                h = np.tanh(h)
        return h

    def act(self, obs: np.ndarray, deterministic: bool | None = None) -> np.ndarray:
        """The environment action(s) for raw observation(s) ``obs``."""
        obs = np.asarray(obs)
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"observation has {obs.shape[-1]} values, the policy expects {self.obs_dim}")
        action = self.mean_action(obs)
        if not (self.deterministic if deterministic is None else deterministic):
            noise = self.rng.standard_normal(action.shape).astype(np.float32)
            action = action + np.exp(self.log_std) * noise
        return self.action_low + (action.astype(np.float64) + 1.0) * 0.5 * (
            self.action_high - self.action_low)

    __call__ = act

    def env_kwargs(self, max_episode_steps: int | None = None) -> dict[str, Any]:
        """Keyword arguments of :func:`safecl.envs.make_env` for the environment the policy was
        trained in (the time limit, the Ant's version), with ``max_episode_steps`` if given."""
        kwargs = dict(self.info.get("env_kwargs") or {})
        kwargs["max_episode_steps"] = int(max_episode_steps or kwargs.get("max_episode_steps")
                                          or self.info.get("max_episode_steps") or 1000)
        return kwargs

    def __repr__(self) -> str:
        i = self.info
        return (f"Policy({i.get('robot')}/{i.get('algo')}/seed{i.get('seed')}, {self.name!r}: "
                f"after epoch {i.get('epoch')} ({i.get('total_steps')} steps) in task "
                f"{i.get('task')!r}, {'deterministic' if self.deterministic else 'stochastic'})")


# --- writing snapshots (called by the training loop) --------------------------------------------


def policy_state(model: Any, normalizer: Any, cfg: Any, action_low: np.ndarray,
                 action_high: np.ndarray, **where: Any) -> dict[str, Any]:
    """The content of a snapshot: tensors and plain values only (``weights_only`` loads it)."""
    from safecl.agents.networks import linear_layers

    with torch.no_grad():
        layers = linear_layers(model.actor.mean)
        state = {
            "format": SNAPSHOT_FORMAT,
            "weights": [layer.weight.detach().t().contiguous().clone() for layer in layers],
            "biases": [layer.bias.detach().clone() for layer in layers],
            "log_std": model.actor.log_std.detach().clone(),
        }
    state.update({
        "obs_mean": torch.from_numpy(np.asarray(normalizer.mean, dtype=np.float64).copy()),
        "obs_var": torch.from_numpy(np.asarray(normalizer.var, dtype=np.float64).copy()),
        "obs_count": float(normalizer.count),
        "obs_clip": float(cfg.obs_clip),
        "action_low": torch.from_numpy(np.asarray(action_low, dtype=np.float64).copy()),
        "action_high": torch.from_numpy(np.asarray(action_high, dtype=np.float64).copy()),
        "info": {"robot": cfg.robot, "algo": cfg.algo, "seed": int(cfg.seed),
                 "fault_model": cfg.fault_model, "max_episode_steps": int(cfg.max_episode_steps),
                 "cost_limit": float(cfg.cost_limit), "env_kwargs": cfg.env_kwargs(), **where},
    })
    return state


def save_policy(state: dict[str, Any], path: str | Path) -> Path:
    """Write a :func:`policy_state` atomically (a reader never sees half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    torch.save(state, buf)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, path)
    return path


# --- reading ------------------------------------------------------------------------------------


def list_policies(run_dir: str | Path) -> list[str]:
    """The snapshot names of a run folder, visits in schedule order, then ``last`` if present."""
    folder = Path(run_dir) / POLICY_DIR
    if not folder.is_dir():
        return []
    visits = []
    for path in folder.glob("*.pt"):
        m = _NAME_RE.match(path.stem)
        if m:
            visits.append((int(m["index"]), path.stem))
    names = [name for _, name in sorted(visits)]
    if (folder / f"{LAST}.pt").exists():
        names.append(LAST)
    return names


def policy_from_state(state: dict[str, Any], name: str = LAST, path: str | Path | None = None,
                      deterministic: bool = True) -> Policy:
    """A :class:`Policy` from a loaded snapshot dictionary."""
    if state.get("format") != SNAPSHOT_FORMAT:
        raise ValueError(f"unknown policy snapshot format {state.get('format')!r} in {path}")
    return Policy(
        weights=[w.numpy().astype(np.float32) for w in state["weights"]],
        biases=[b.numpy().astype(np.float32) for b in state["biases"]],
        log_std=state["log_std"].numpy().astype(np.float32),
        obs_mean=state["obs_mean"].numpy(),
        obs_var=state["obs_var"].numpy(),
        obs_clip=float(state["obs_clip"]),
        action_low=state["action_low"].numpy(),
        action_high=state["action_high"].numpy(),
        info={**state["info"], "name": name, "path": str(path) if path else None},
        deterministic=deterministic,
    )


def load_policy(run_dir: str | Path, checkpoint: str = LAST, *, deterministic: bool = True,
                seed: int = 0) -> Policy:
    """The policy of a run folder: ``checkpoint`` is a snapshot name or a ``.pt`` path.

    Names are those of :func:`list_policies`: ``"last"`` (default; the newest policy) or
    ``"visit<k>-<task>"``, e.g. ``"visit3-front"``; ``"visit3"`` alone is accepted too. A run
    folder without a ``policies/`` folder (trained before snapshots existed) raises
    :class:`PolicyNotFoundError` saying how to get one. ``deterministic=False`` samples actions,
    drawn from a generator seeded with ``seed``.

    >>> policy = load_policy("runs/x", "visit3-front")        # doctest: +SKIP
    >>> obs, _ = env.reset(seed=0); action = policy(obs)      # doctest: +SKIP
    """
    run_dir = Path(run_dir)
    candidate = Path(checkpoint)
    if candidate.suffix == ".pt" and candidate.is_file():
        path, name = candidate, candidate.stem
    else:
        if not run_dir.is_dir():
            raise PolicyNotFoundError(f"run folder {run_dir} does not exist")
        names = list_policies(run_dir)
        if not names and not (run_dir / CONFIG_NAME).is_file():
            raise PolicyNotFoundError(f"{run_dir} is not a run folder (it has no config.json): "
                                      "give the folder that safecl train or safecl grid wrote")
        if not names:
            raise PolicyNotFoundError(
                f"{run_dir} holds no policy snapshots ({POLICY_DIR}/ is missing): it was trained "
                "before snapshots were kept; retrain it (safecl train ... --overwrite) to get them")
        name = checkpoint
        if name not in names:
            matches = [n for n in names if n.startswith(f"{checkpoint}-")]
            if len(matches) != 1:
                raise PolicyNotFoundError(
                    f"{run_dir} has no policy {checkpoint!r}; it has: {', '.join(names)}")
            name = matches[0]
        path = run_dir / POLICY_DIR / f"{name}.pt"
    state = torch.load(path, weights_only=True)
    return policy_from_state(state, name, path, deterministic).seed(seed)
