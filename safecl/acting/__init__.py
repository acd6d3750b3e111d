"""Acting: a trained policy used outside training.

- :mod:`safecl.acting.policy`: policy snapshots as small files and :func:`load_policy`, the one
  boundary for acting (``safecl.load_policy`` is the same function);
- :mod:`safecl.acting.evaluate`: a policy's return, cost and length per task;
- :mod:`safecl.acting.video`: headless, captioned videos of its episodes.
"""
