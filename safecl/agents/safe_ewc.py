"""Safe EWC (the paper's proposal): PPO+EWC trained on the cost-shaped reward r - beta * c.

beta = 5 in the paper: the maximum reward of PPO+EWC divided by its maximum cost (spec §1). The
shaping changes what the agent learns from only; the training loop logs the task return
(``Metrics/EpRet``) and the shaped return (``Metrics/EpRetShaped``) side by side.
"""

from __future__ import annotations

import torch

from safecl.agents.ppo import PPO


class SafeEWC(PPO):
    def learning_reward(self, reward: torch.Tensor, cost: torch.Tensor) -> torch.Tensor:
        return reward - self.cfg.cost_beta * cost
