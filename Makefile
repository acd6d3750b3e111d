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
	$(PY) -m safecl.experiments.book --profile $(PROFILE) --train $(TRAIN)

# The tests that compare with the authors' published logs need a copy: fetched here (pinned,
# checksummed, cached; a no-op when a copy exists), else those tests are skipped, as said.
test: setup-test
	@$(PY) -m safecl.cli reference fetch || echo "make test: no copy of the authors' published logs; the tests that compare with them will be skipped"
	$(PY) -m pytest -q --nbval-lax --nbval-current-env tests notebooks

# The fast tier, a few minutes: tests/ without the tests marked slow (pytest -m slow lists them:
# the notebooks, the book build, killed and resumed processes, grids, compiled runs).
test-fast: setup-test
	$(PY) -m pytest -q -m "not slow" tests

clean-book:
	rm -rf _build
