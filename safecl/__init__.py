"""safecl: safe continual reinforcement learning on MuJoCo robots that lose legs.

The library behind the reproducible book of Coursey, Quinones-Grueiro and Biswas (ECC 2025),
"On the Design of Safe Continual RL Methods for Control of Nonlinear Systems":

- the study's vocabulary: :mod:`safecl.study` (robots, tasks, fault models, the paper's
  sequence), :mod:`safecl.algorithms` (the algorithm registry), :mod:`safecl.columns` (the
  log's column names), :mod:`safecl.paper_numbers`, :mod:`safecl.config` (``TrainConfig``);
- :mod:`safecl.envs`: HalfCheetah and Ant with a velocity cost, leg-loss faults, task schedules;
- :mod:`safecl.agents`: PPO, PPO+EWC, Safe EWC, PPO-Lagrangian, CPO on shared pieces, and
  :mod:`safecl.fast`, their fast and compiled variants;
- :mod:`safecl.training`: the one on-policy training loop, resumable and deterministic, over
  :mod:`safecl.runfolder` (run folders that survive crashes);
- :mod:`safecl.acting`: use a trained run: ``safecl.acting.load_policy``, evaluation per task,
  captioned videos;
- :mod:`safecl.metrics` and :mod:`safecl.reporting`: the paper's metrics and tables, figures,
  robust comparisons and benchmarks, on :mod:`safecl.stats`, the one module of intervals and
  tests over seeds;
- :mod:`safecl.grid`: grids of runs, a run cache, local and Ray backends;
  :mod:`safecl.studies`: the registered studies, their stages and choices;
  :mod:`safecl.analysis`: what the chapters compute; :mod:`safecl.book`: the book's pipeline;
  :mod:`safecl.cli`: the ``safecl`` command.
"""

from safecl._gl import choose_gl_backend

choose_gl_backend()

__version__ = "0.1.0"

