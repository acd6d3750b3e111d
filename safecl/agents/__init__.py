"""Agents: one module per algorithm over shared networks, buffer and EWC pieces.

========== ===================================================== ==========================
name       what                                                   module
========== ===================================================== ==========================
ppo        clipped PPO with KL early stop                         :mod:`.ppo`
ppo-ewc    PPO + EWC on the actor (the paper's continual agent)   :mod:`.ppo`, :mod:`.ewc`
safe-ewc   PPO + EWC on r - beta c (the paper's proposal)         :mod:`.safe_ewc`
ppo-lag    PPO-Lagrangian                                         :mod:`.ppo_lag`
ppo-lag-ewc PPO-Lagrangian + EWC (beta learned; beyond the paper) :mod:`.ppo_lag`
cpo        constrained policy optimisation (the paper's safe one) :mod:`.cpo`
cpo-ewc    CPO + EWC in the reward surrogate (beyond the paper)   :mod:`.cpo`
trpo       CPO's trust-region step without the constraint         :mod:`.cpo`
========== ===================================================== ==========================
"""

from __future__ import annotations

from safecl.agents.base import Agent, UpdateProgress
from safecl.agents.ewc import EWC
from safecl.config import ALGORITHMS, TrainConfig

__all__ = ["Agent", "UpdateProgress", "make_agent", "uses_ewc"]


def uses_ewc(algo: str) -> bool:
    return algo.endswith("-ewc")


def make_agent(cfg: TrainConfig, obs_dim: int, act_dim: int) -> Agent:
    """Build the agent named by ``cfg.algo`` (EWC attached for the ``*-ewc`` algorithms)."""
    from safecl.agents.ppo import PPO
    from safecl.agents.ppo_lag import PPOLagrangian
    from safecl.agents.safe_ewc import SafeEWC

    ewc = EWC(cfg.ewc_lambda) if uses_ewc(cfg.algo) else None
    if cfg.algo in ("ppo", "ppo-ewc"):
        return PPO(cfg, obs_dim, act_dim, ewc)
    if cfg.algo == "safe-ewc":
        return SafeEWC(cfg, obs_dim, act_dim, ewc)
    if cfg.algo in ("ppo-lag", "ppo-lag-ewc"):
        return PPOLagrangian(cfg, obs_dim, act_dim, ewc)
    if cfg.algo in ("cpo", "cpo-ewc", "trpo"):
        from safecl.agents.cpo import CPO, TRPO

        return (TRPO if cfg.algo == "trpo" else CPO)(cfg, obs_dim, act_dim, ewc)
    raise ValueError(f"unknown algorithm {cfg.algo!r}; choose from {ALGORITHMS}")
