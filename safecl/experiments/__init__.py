"""Studies as grids of runs: specs and the run cache (:mod:`.grid`), backends that run them
(:mod:`.backends`: one driver loop, :mod:`.driver`, over :mod:`.local_backend` or
:mod:`.ray_backend`), what the notebooks read back (:mod:`.report`) and the book pipeline
(:mod:`.book`)."""
