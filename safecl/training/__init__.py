"""Training: the one on-policy loop every agent shares, and what it calls each epoch.

- :mod:`safecl.training.train`: :func:`~safecl.training.train.train`, the loop, resumable and
  deterministic (read it top to bottom: collect, update, evaluate, record, checkpoint);
- :mod:`safecl.training.rollout`: collecting one epoch of on-policy experience, with the
  episode tracker and explicit time-limit bootstrapping;
- :mod:`safecl.training.train_eval`: the deterministic evaluation on every task of the run;
- :mod:`safecl.training.tblog`: the optional TensorBoard mirror of the progress log.

Where a run's files live and how they survive a crash is :mod:`safecl.runfolder`.
"""
