# Set-up and entry points. `make demo` and `make test` work on a fresh machine: they create .venv from
# the lockfile first (python3 >= 3.11 and network access to PyPI are all they need).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PYTEST := $(BIN)/python -m pytest -n 2 -p no:cacheprovider
# The web viewer's JavaScript (three.js, glTF-Validator), pinned by web/package-lock.json; installed when npm exists
# (without it the web tests skip and `strata web` says to run `make web`).
WEB_STAMP := web/node_modules/.installed
WEB_DEPS := $(if $(shell command -v npm 2>/dev/null),$(WEB_STAMP))
# Blender's bpy (PyPI wheel, ~1 GB installed) for the add-on's renders (docs/blender.md). It pins its own numpy, so it
# gets its own environment; built for `make test` when $(PYTHON) is CPython 3.11, the only Python bpy 5.0 supports.
BLENDER_VENV := .venv-blender
BLENDER_STAMP := $(BLENDER_VENV)/.installed
BLENDER_DEPS := $(if $(shell $(PYTHON) -c 'import sys; print("yes" if sys.version_info[:2] == (3, 11) else "")' \
	2>/dev/null),$(BLENDER_STAMP))

.PHONY: setup demo test test-quick fuzz lint lock bench web bench-web blender

$(STAMP): requirements.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	# compile (and cache) the numba kernels once, by a small demo run, so a first real command starts at once
	$(BIN)/strata demo --views 16 --resolution 32 --faces 500 -o $(VENV)/warm-up --overwrite >/dev/null
	rm -rf $(VENV)/warm-up
	touch $(STAMP)

setup: $(STAMP)

$(WEB_STAMP): web/package.json web/package-lock.json
	cd web && npm ci --no-audit --no-fund --loglevel=error
	touch $(WEB_STAMP)

web: $(WEB_STAMP)

# Test-only dependencies (Mitsuba 3 renders the scan route's ground truth), pinned apart from what Strata needs to run.
OPTIONAL_STAMP := $(VENV)/.optional-installed
$(OPTIONAL_STAMP): $(STAMP) requirements-optional.lock
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements-optional.lock
	touch $(OPTIONAL_STAMP)

$(BLENDER_STAMP): blender/requirements.lock
	$(PYTHON) -m venv $(BLENDER_VENV)
	$(BLENDER_VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r blender/requirements.lock
	touch $(BLENDER_STAMP)

blender: $(BLENDER_STAMP)

demo: $(STAMP)
	$(BIN)/strata demo -o demo_out --overwrite

test: $(STAMP) $(OPTIONAL_STAMP) $(WEB_DEPS) $(BLENDER_DEPS)
	$(BIN)/ruff check strata tests bench
	$(PYTEST) tests

test-quick: $(STAMP) $(WEB_DEPS)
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
