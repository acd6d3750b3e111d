"""Acting: a trained policy used outside training.

- :mod:`safecl.acting.policy`: policy snapshots as small files and :func:`load_policy`, the one
  boundary for acting, also importable as ``from safecl.acting import load_policy``;
- :mod:`safecl.acting.evaluate`: a policy's return, cost and length per task;
- :mod:`safecl.acting.video`: headless, captioned videos of its episodes.
"""

from safecl.acting.policy import Policy, PolicyNotFoundError, list_policies, load_policy

__all__ = ["Policy", "PolicyNotFoundError", "list_policies", "load_policy"]
