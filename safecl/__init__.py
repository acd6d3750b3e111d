"""safecl: safe continual reinforcement learning on MuJoCo robots that lose legs.

The library behind the reproducible book of Coursey, Quinones-Grueiro and Biswas (ECC 2025),
"On the Design of Safe Continual RL Methods for Control of Nonlinear Systems":

- :mod:`safecl.envs`: HalfCheetah and Ant with a velocity cost, leg-loss faults, task schedules;
- :mod:`safecl.agents`: PPO, PPO+EWC, Safe EWC, PPO-Lagrangian, CPO on shared pieces;
- :mod:`safecl.train`: the one on-policy training loop, resumable and deterministic, over
  :mod:`safecl.rollout` (collecting an epoch), :mod:`safecl.train_eval` and
  :mod:`safecl.runfolder`; :mod:`safecl.columns` names every column of its log;
- :mod:`safecl.metrics` and :mod:`safecl.plots`: the paper's metrics, tables and figures;
- :mod:`safecl.experiments`: grids of runs, a run cache, local and Ray backends;
- :func:`load_policy` (:mod:`safecl.policy`), :mod:`safecl.evaluate`, :mod:`safecl.video`: use a
  trained run: act, evaluate per task, record captioned videos.
"""

from safecl._gl import choose_gl_backend

choose_gl_backend()

__version__ = "0.1.0"


def __getattr__(name: str):
    # Lazy, so that ``import safecl`` stays light (no torch until a policy is loaded).
    if name in ("load_policy", "Policy", "list_policies"):
        from safecl import policy

        return getattr(policy, name)
    raise AttributeError(f"module 'safecl' has no attribute {name!r}")
