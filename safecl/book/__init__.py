"""Building the book: the pipeline behind ``make book`` and what its chapters share.

- :mod:`.build`: train the chapters' studies, execute the notebooks with papermill, build the
  HTML (``python -m safecl.book.build``);
- :mod:`.chapters`: one :class:`~.chapters.Chapter` entry per notebook, with :mod:`.parameters`,
  the parameters several chapters share;
- :mod:`.report`: what a chapter reads and says of runs (loading, progress, scale, timings);
- :mod:`.glued`: values a notebook computes for another page (myst-nb's glue).
"""
