# The two commands of the README: `make book` (build the HTML book) and `make test`.
# Both create or reuse .venv and install what they need (scripts/setup.sh). `make book` also
# fetches the authors' published logs when no copy is found (see `safecl reference --help`).
PROFILE ?= quick
TRAIN ?= yes
PY := .venv/bin/python
export MPLBACKEND := Agg

.PHONY: setup setup-test book test test-fast clean-book

setup:
	@bash scripts/setup.sh

setup-test:
	@bash scripts/setup.sh --test

book: setup
	$(PY) -m safecl.experiments.book --profile $(PROFILE) $(if $(filter no,$(TRAIN)),--no-train,)

test: setup-test
	$(PY) -m pytest -q --nbval-lax --nbval-current-env tests notebooks

# The fast tier, a few minutes: tests/ without the tests marked slow (pytest -m slow lists them:
# the notebooks, the book build, killed and resumed processes, grids, compiled runs).
test-fast: setup-test
	$(PY) -m pytest -q -m "not slow" tests

clean-book:
	rm -rf _build
