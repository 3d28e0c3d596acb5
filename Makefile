# Set-up and entry points. `make demo` and `make test` work on a fresh machine: they create .venv from
# the lockfile first (python3 >= 3.11 and network access to PyPI are all they need).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PYTEST := $(BIN)/python -m pytest -n 2 -p no:cacheprovider

.PHONY: setup demo test test-quick fuzz lint lock bench

$(STAMP): requirements.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/strata demo -o demo_out --overwrite

test: $(STAMP)
	$(BIN)/ruff check strata tests bench
	$(PYTEST) tests

test-quick: $(STAMP)
	$(PYTEST) -m "not slow" tests

fuzz: $(STAMP)
	STRATA_FUZZ_EXAMPLES=10000 $(PYTEST) -m fuzz tests/fuzz

lint: $(STAMP)
	$(BIN)/ruff check strata tests bench

bench: $(STAMP)
	$(BIN)/python bench/hull.py

lock: $(STAMP)
	(echo "# Pinned dependency set for Strata (Python 3.11, Linux x86-64). Regenerate: make lock"; \
	 $(BIN)/python -m pip freeze --all --exclude-editable | grep -v -E '^(-e|pip==)') > requirements.lock
