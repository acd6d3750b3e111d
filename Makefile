# The two commands of the README: `make book` (build the HTML book) and `make test`.
# Both create or reuse .venv and install what they need (scripts/setup.sh). `make book` also
# fetches the authors' published logs when no copy is found (see `safecl reference --help`).
# PROFILE: paper (default: the paper's scale, built from the committed runs of results/paper),
# quick or smoke. TRAIN: auto (default: train the missing runs of quick and smoke, never the
# ~9 hours of paper runs, which `safecl grid --profile paper` makes), yes or no.
PROFILE ?= paper
TRAIN ?= auto
PY := .venv/bin/python
export MPLBACKEND := Agg

.PHONY: setup setup-test book test test-fast clean-book

setup:
	@bash scripts/setup.sh

setup-test:
	@bash scripts/setup.sh --test

book: setup
	$(PY) -m safecl.book.build --profile $(PROFILE) --train $(TRAIN)

# The tests that compare with the authors' published logs need a copy: fetched here (pinned,
# checksummed, cached; a no-op when a copy exists), else those tests are skipped, as said.
# tests/ runs on one pytest-xdist worker per core (tests/conftest.py keeps each test file on one
# worker, every test that starts a Jupyter kernel on the same one, and the longest first, which
# --no-loadscope-reorder keeps); the notebooks then run under nbval in one process, cell after
# cell (nbval's cells are one kernel's sequence). Both run, and the target fails if either failed.
test: setup-test
	@$(PY) -m safecl.cli reference fetch || echo "make test: no copy of the authors' published logs; the tests that compare with them will be skipped"
	@$(PY) -m safecl.cli reference fetch --followup || echo "make test: no copy of the follow-up study's logs; the tests that read them will be skipped"
	@status=0; \
	$(PY) -m pytest -q -n auto --dist loadgroup --no-loadscope-reorder tests || status=1; \
	$(PY) -m pytest -q --nbval-lax --nbval-current-env notebooks || status=1; \
	exit $$status

# The fast tier, a few minutes: tests/ without the tests marked slow (pytest -m slow lists them:
# the notebooks, the book build, killed and resumed processes, grids, compiled runs).
test-fast: setup-test
	$(PY) -m pytest -q -n auto --dist loadgroup --no-loadscope-reorder -m "not slow" tests

clean-book:
	rm -rf _build
