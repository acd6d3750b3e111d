"""Running studies: run specs and their cache folders, one driver loop over local and Ray backends.

- :mod:`.specs`: :class:`~.specs.RunSpec` (a config, a name, its folder by config hash) and the
  paper study's grids of robots x algorithms x seeds;
- :mod:`.backends`: :func:`~.backends.run_grid` and :func:`~.backends.grid_status`, over
  :mod:`.driver` (the one driver loop), :mod:`.local_backend` and :mod:`.ray_backend`;
- :mod:`.fork`: a run started from another run's kept checkpoint.

What a study runs is :mod:`safecl.studies`; this package runs whatever specs it is given.
"""
